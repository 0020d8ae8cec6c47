"""Order sweep: raise the orders of K_x, K_theta, H_x and H_theta from minimal until the cost stops improving.

Greedy, one filter at a time: from the current orders, each of the four is
raised by one in turn (a synthesis of ``starts`` starts each, on the same
design plant and constraints as ``etiso optimize``), and the raise that
lowers the best feasible H2 cost most is taken.

Order continuation: a raise starts from the best design of the orders it
raises (one more real mode of zero residue, the same closed loop) and from
perturbed copies of it (multistart.continuation_starts).  A filter of order
n + 1 contains every filter of order n, so a raise never costs more: when no
start improves on it, the raised orders keep the lower design, embedded
(``inherited``), and the sweep's costs fall monotonically along its path.  Each start is a local
optimum, so one raise that does not pay does not end the sweep: it stops when
``patience`` (2) rounds in a row have not improved on the best cost so far by
``tol`` (2 %), and reports the orders of that best cost.  A round with no
feasible design at all (the H-infinity bound on theta not met) raises on,
since a higher order may reach it.

Examples
--------
>>> rows = [SweepStep(Orders(K_x=2, K_theta=2, H_x=1, H_theta=1), 120.0, 1, 2, 3.0, "start")]
>>> print(orders_table("omnisens", 94, rows[0].orders))
configuration    P   K_x  K_theta  H_x  H_theta
omnisens        94     2        2    1        1
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from .multistart import Orders, continuation_starts, raised_filters, synthesise
from .objective import Constraints

MINIMAL = Orders(K_x=2, K_theta=2, H_x=1, H_theta=1)  #: proper K with a pole pair, first-order blends


@dataclasses.dataclass(frozen=True)
class SweepStep:
    orders: Orders
    cost: float  #: best feasible exact H2 cost over the starts (inf: none feasible)
    feasible: int
    starts: int
    wall_s: float
    raised: str  #: which filter's order this step raised ("start" for the first)
    filters: list | None = None  #: the best design's filters (contract order), None if none was feasible
    inherited: bool = False  #: no start beat the lower design: these are its filters with a zero-residue mode


def _best_cost(res) -> float:
    return float(res.best.cost) if res.best is not None else float("inf")


def sweep_orders(gp_design, gamma: float, *, sampled, starts: int = 2, jobs: int = 1, seed: int = 0,
                 constraints: Constraints = Constraints(stability_margin=3e-4), max_iter: int = 100, tol: float = 0.02,
                 start: Orders = MINIMAL, max_order: int = 10, patience: int = 2,
                 log=None, scheduler: str | None = None) -> tuple[Orders, list[SweepStep]]:
    """The chosen orders and every synthesis the sweep ran, in order."""
    def run(orders: Orders, raised: str, parent: SweepStep | None = None) -> SweepStep:
        t0 = time.perf_counter()
        warm = None
        if parent is not None and parent.filters is not None:
            rng = np.random.default_rng([seed, 1, *orders.in_contract_order()])
            warm = continuation_starts(parent.filters, raised, starts, rng)
        res = synthesise(gp_design, orders, gamma, starts=starts, jobs=jobs, seed=seed, constraints=constraints,
                         max_iter=max_iter, sampled=sampled, warm=warm, scheduler=scheduler)
        cost, filters, inherited = _best_cost(res), getattr(res.best, "filters", None), False
        if warm is not None and not cost <= parent.cost:  # the lower design, embedded, is still the best
            cost, filters, inherited = parent.cost, raised_filters(parent.filters, raised), True
        step = SweepStep(orders, cost, sum(r.feasible for r in res.starts), starts, time.perf_counter() - t0,
                         raised, filters, inherited)
        if log:
            log(f"  {raised:>8}: {_fmt(orders)}  cost {step.cost:.5g}{' (inherited)' if inherited else ''}  "
                f"feasible {step.feasible}/{starts}  {step.wall_s:.0f} s")
        return step

    current = run(start, "start")
    history = [current]
    chosen, stale = current, 0
    while True:
        trials = []
        for name in ("K_x", "K_theta", "H_x", "H_theta"):
            value = getattr(current.orders, name) + 1
            if value <= max_order:
                trials.append(run(dataclasses.replace(current.orders, **{name: value}), name, current))
        if not trials:
            return chosen.orders, history
        history.extend(trials)
        best = min(trials, key=lambda s: s.cost)
        if not np.isfinite(best.cost):  # none feasible yet: raise on, the smallest total order first
            current = min(trials, key=lambda s: s.orders.total)
            continue
        # a feasible design always beats none (with tol = 1, inf * 0 would be nan and keep an infeasible start)
        if not np.isfinite(chosen.cost) or best.cost < chosen.cost * (1.0 - tol):
            chosen, stale = best, 0
        else:
            stale += 1  # a raise that did not pay; look further before stopping (starts are local optima)
            if stale >= patience:
                return chosen.orders, history
        current = best


def _fmt(o: Orders) -> str:
    return f"K_x {o.K_x}, K_theta {o.K_theta}, H_x {o.H_x}, H_theta {o.H_theta}"


def orders_table(name: str, plant_states: int, orders: Orders, paper: tuple | None = None) -> str:
    """One configuration's row of the paper's Table 2 (states of P, K_x, K_theta, H_x, H_theta)."""
    lines = [f"{'configuration':<14}{'P':>4}{'K_x':>6}{'K_theta':>9}{'H_x':>5}{'H_theta':>9}"]
    lines.append(f"{name:<14}{plant_states:>4}{orders.K_x:>6}{orders.K_theta:>9}{orders.H_x:>5}{orders.H_theta:>9}")
    if paper:
        lines.append(f"{'  (paper)':<14}{paper[0]:>4}{paper[1]:>6}{paper[2]:>9}{paper[3]:>5}{paper[4]:>9}")
    return "\n".join(lines)


#: The paper's Table 2: states of P, K_x, K_theta, H_x, H_theta.
PAPER_TABLE_2 = {"omnisens": (94, 6, 4, 6, 1), "brs_t360": (84, 8, 6, 7, 3)}


def run_sweep(config: str, starts: int, jobs: int, seed: int, out: str, fs: float = 1024.0, force: bool = False,
              tol: float = 0.02, log=print, scheduler: str | None = None) -> dict:
    """``etiso sweep``: the sweep on a configuration's design plant; writes ``out`` (JSON) and returns it."""
    import json
    from pathlib import Path

    from offline_opt.atomic import write_text_atomic
    from offline_opt.config import ConfigError
    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import design_plants

    if Path(out).exists() and not force:
        raise FileExistsError(f"{out} already exists (pass --force to overwrite)")
    if starts < 1 or jobs < 1:
        raise ConfigError("--starts and --jobs: must be at least 1")
    cfg = load_configuration(config)
    sp = cfg.synthesis
    gp_design, gp = design_plants(cfg, fs)
    t0 = time.perf_counter()
    log(f"{cfg.name}: order sweep, {starts} start(s) per trial, stop below {100 * tol:g} % improvement")
    chosen, history = sweep_orders(gp_design, sp.gamma_theta, sampled=(gp, fs), starts=starts, jobs=jobs, seed=seed,
                                   constraints=Constraints.of(sp), max_iter=sp.max_iter,
                                   tol=tol, log=log, scheduler=scheduler)
    doc = {"config": cfg.name, "plant_states": gp.states, "chosen": dataclasses.asdict(chosen),
           "paper_table_2": dict(zip(("P", "K_x", "K_theta", "H_x", "H_theta"), PAPER_TABLE_2.get(cfg.name, ()))),
           "tol": tol, "starts_per_trial": starts, "seed": seed, "gamma_theta": sp.gamma_theta,
           "wall_s": time.perf_counter() - t0,
           "trials": [{"orders": dataclasses.asdict(s.orders), "raised": s.raised,
                       "h2_cost": s.cost if np.isfinite(s.cost) else None, "feasible": s.feasible,
                       "inherited": s.inherited, "starts": s.starts, "wall_s": s.wall_s} for s in history]}
    write_text_atomic(out, json.dumps(doc, indent=1), overwrite=force)
    log(orders_table(cfg.name, gp.states, chosen, PAPER_TABLE_2.get(cfg.name)))
    return doc
