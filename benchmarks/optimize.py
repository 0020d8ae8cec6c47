"""Benchmark: 30 seeded starts per configuration on 2 processes; wall time, evaluations per second, spread.

Run:  .venv/bin/python benchmarks/optimize.py [--starts 30] [--jobs 2] [--out DIR] [--configs omnisens brs_t360]
                                             [--constraint-costs N] [--profile]

Per configuration, in one run: the synthesis wall time (goal <= 60 s) and the whole command's (goal <= 90 s),
evaluations a second, the spread of the starts' costs, the ratio to the full-order bound (riccati_h2_cost;
goals 1.3 OmniSens, 1.05 BRS-T360), the starts within 1 % of the best (goal >= 5) and the feasible ones (30/30).

* ``--constraint-costs N``: the same design problem, N starts, with the shipped constraints, without
  ``max_sensitivity`` and without the damping cones: the best cost of each and its ratio to the shipped one.
* ``--profile``: where one start's time goes (cProfile, the top 15 by cumulative time).
* ``--no-screen``: every start runs the full ``max_iter`` (the optimiser before screen-and-polish).
* ``--no-shipped-start``: start 0 from the nominal design, not the configuration's shipped warm start (the
  random starts alone).

The bounds come from the on-disk cache when they were computed before (``ETISO_CACHE_DIR``): point it at an
empty folder for a cold run; the line says which were cached and how long they took.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=30)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--configs", nargs="+", default=["omnisens", "brs_t360"])
    ap.add_argument("--constraint-costs", type=int, default=0, metavar="N")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--skip-main", action="store_true", help="only --constraint-costs / --profile")
    ap.add_argument("--no-screen", action="store_true", help="every start runs max_iter (no screen and polish)")
    ap.add_argument("--no-shipped-start", action="store_true", help="start 0 from the nominal design")
    args = ap.parse_args()
    from offline_opt.runtime.machine import machine_line

    print(f"optimiser benchmark; {machine_line()}", flush=True)
    if args.constraint_costs or args.profile:
        for name in args.configs:
            extras(name, args)
    if args.skip_main:
        return 0
    from offline_opt.optimize import DesignRejected, run_optimize

    out_root = Path(args.out or tempfile.mkdtemp(prefix="etiso-bench-"))
    for name in args.configs:
        t0 = time.perf_counter()
        try:
            s = run_optimize(name, args.starts, args.jobs, args.seed, str(out_root / name), 1024.0, True, quiet=True,
                             shipped_start=not args.no_shipped_start,
                             **({"screen_iter": None} if args.no_screen else {}))
            status = "exported"
            wall, evals = s["synthesis_wall_s"], s["evaluations"]
            spread = s["cost_spread"]
            extra = (f"h2_cost {s['h2_cost']:.5g} hinf_theta {s['hinf_theta']:.4g}; feasible {s['feasible_starts']}/"
                     f"{s['starts']} (goal all); within 1 % of the best {spread['within_1pct_of_best']} (goal >= 5); "
                     f"cost min/median/max {spread['min']:.4g}/{spread['median']:.4g}/{spread['max']:.4g}; "
                     f"whole command {time.perf_counter() - t0:.1f} s (plant, synthesis, checks, bounds, export)")
            if s.get("riccati_h2_cost"):
                extra += f"; full-order H2 infimum {s['riccati_h2_cost']:.5g} (ours {s['h2_cost'] / s['riccati_h2_cost']:.3g}x)"
            if s.get("sampled_h2_bound"):
                extra += (f"; sampled_h2_bound {s['sampled_h2_bound']:.5g} (floor {s['sampled_h2_bound_floor']:.5g}; "
                          f"ours {s['h2_cost_over_sampled_bound']:.3g}x, goal 1.3 OmniSens, 1.1 BRS-T360)")
            extra += (f"; feasible {s['feasible_starts']}/{s['starts']} (goal >= 27/30), within 1 % of the best "
                      f"{spread['within_1pct_of_best']} (goal >= 10/30); start 0: {s.get('start_0')}; "
                      f"{s.get('explorers')} explorers, the best a {s.get('best_origin')} start; "
                      f"{explorer_figures(s)}")
            ny = s.get("h2_cost_at_nyquist")
            if ny:
                extra += (f"; split at fs/2 = {ny['nyquist_hz']:g} Hz: ours {ny['design_below']:.4g} below "
                          f"(acausal bound {ny['acausal_below']:.4g}, {ny['design_below'] / ny['acausal_below']:.3g}x), "
                          f"{ny['design_above']:.5g} above (open loop {ny['open_loop_above']:.5g})")
            extra += (f"; bounds {s.get('bounds_wall_s', float('nan')):.1f} s "
                      f"(from the cache: {', '.join(k for k, v in s.get('bounds_cached', {}).items() if v) or 'none'}); "
                      f"polished {sum(s.get('polished_per_start') or [])} of {s['starts']}")
            if s.get("riccati_x_loop_h2_cost"):
                extra += (f", x loop with our theta loop {s['riccati_x_loop_h2_cost']:.5g} "
                          f"({s['h2_cost'] / s['riccati_x_loop_h2_cost']:.3g}x)")
        except DesignRejected as exc:
            status, wall, evals, extra = "rejected", time.perf_counter() - t0, float("nan"), str(exc)
        print(f"{name}: {status}; synthesis wall {wall:.1f} s (target 60 s); "
              f"{evals / wall if evals == evals else float('nan'):.1f} evaluations/s; {extra}")
    return 0


def explorer_figures(s: dict) -> str:
    """The explorers' and the hops' own feasible counts and costs (summary.json's per-start lists)."""
    parts = []
    for label, keep in (("explorers", lambda o: o != "hop"), ("hops", lambda o: o == "hop")):
        idx = [i for i, o in enumerate(s["origin_per_start"]) if keep(o)]
        costs = sorted(s["costs_per_start"][i] for i in idx if s["feasible_per_start"][i])
        parts.append(f"{label}: {len(costs)}/{len(idx)} feasible, best {costs[0]:.5g}" if costs
                     else f"{label}: 0/{len(idx)} feasible")
    return "; ".join(parts)


def extras(name: str, args) -> None:
    """--constraint-costs and --profile for one configuration."""
    import cProfile
    import dataclasses
    import pstats

    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import design_plants
    from offline_opt.synthesis.multistart import Orders, synthesise
    from offline_opt.synthesis.objective import Constraints

    cfg = load_configuration(name)
    sp = cfg.synthesis
    gp_design, gp = design_plants(cfg, 1024.0)
    orders = Orders(**dataclasses.asdict(sp.orders))
    shipped = Constraints.of(sp)
    kw = dict(seed=args.seed, max_iter=sp.max_iter, sampled=(gp, 1024.0))
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        res = synthesise(gp_design, orders, sp.gamma_theta, starts=1, jobs=1, constraints=shipped, **kw)
        prof.disable()
        print(f"{name}: profile of one start ({res.wall_s:.1f} s, {res.starts[0].nfev} evaluations), "
              f"top 15 by cumulative time:")
        pstats.Stats(prof).sort_stats("cumulative").print_stats(15)
    if args.constraint_costs:
        variants = {"shipped": shipped,
                    "no max_sensitivity": dataclasses.replace(shipped, max_sensitivity=0.0),
                    "no damping cones": dataclasses.replace(shipped, min_damping=0.0, coupled_min_damping=0.0)}
        base = None
        for label, cons in variants.items():
            res = synthesise(gp_design, orders, sp.gamma_theta, starts=args.constraint_costs, jobs=args.jobs,
                             constraints=cons, **kw)
            cost = res.best.cost if res.best is not None else float("nan")
            base = cost if base is None else base
            print(f"{name}: constraints {label:>18}: best of {args.constraint_costs} starts {cost:.5g} "
                  f"({cost / base:.3f}x the shipped), feasible {sum(r.feasible for r in res.starts)}/"
                  f"{args.constraint_costs}, {res.wall_s:.1f} s", flush=True)


if __name__ == "__main__":
    sys.exit(main())
