"""SISO against MIMO: the theta loop designed on its own, or as the x loop's auxiliary (the paper's Fig. 8).

*SISO*: each start first minimises the theta residual alone, ||T_w->z1||_2 over
K_theta and H_theta (the theta loop weighted by 1/xi_theta, no H-infinity bound:
nothing else to trade against; the x loop held at its start), then holds K_theta
and H_theta and minimises ||T_w->z2||_2 over K_x and H_x.  *MIMO*: the paper's joint design, min ||T_w->z2||_2 subject to
||T_w->z1||_inf < gamma_theta, as ``etiso optimize`` runs it.  Both use the same
orders, seeds, design plant and sampled-stability check.

The predicted platform ASDs come from the exported second-order sections
through the node graph's sampled model (:class:`offline_opt.plant.sampled_graph.SampledGraph`),
the same prediction ``etiso analyze`` sets beside a bag.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from offline_opt.models.spectra import band_rms
from .objective import Constraints, DesignProblem, si_sos
from .multistart import (COUPLED_RESOLUTION, Orders, coupled_radius, design_grid, initial_filters, optimise_start,
                        synthesise)

GAMMA_OFF = 1.0e12  #: an H-infinity bound that never binds
_W: dict = {}


def _init(gp, gp_check, fs, orders, constraints, max_iter, seed):
    _W.update(gp=gp, gp_check=gp_check, fs=fs, orders=orders, constraints=constraints, max_iter=max_iter, seed=seed)


def _problem(filters, objective_output, fixed=()):
    w = _W
    return DesignProblem(w["gp"], filters, GAMMA_OFF, f_grid=design_grid(), constraints=w["constraints"],
                         objective_output=objective_output, fixed=fixed)


def _siso_start(index: int) -> dict:
    """One SISO start: theta loop for z1, then the x loop for z2 with the theta loop held."""
    from .discrete import discrete_check

    w = _W
    rng = np.random.default_rng([w["seed"], index])
    for _ in range(50):  # as synthesis._run_start: seeded draws until the loops start stable
        filters = initial_filters(w["gp"], w["orders"], rng, index)
        first = _problem(filters, 0, fixed=(2, 3))  # the x loop held at its start: no say in the theta design
        if first.abscissa(first.pack()) < -first.margin or index == 0:
            break
    t0 = time.perf_counter()
    r1 = optimise_start(first, first.pack(), index, w["max_iter"])
    for flt, th in zip(first.filters, first.split(r1.theta)):
        flt.params = th
    second = _problem(first.filters, 1, fixed=(0, 1))
    r2 = optimise_start(second, second.pack(), index, w["max_iter"])
    for flt, th in zip(second.filters, second.split(r2.theta)):
        flt.params = th
    theta_exact = _problem(second.filters, 0).exact(second.pack())
    feasible = bool(r2.feasible and np.isfinite(theta_exact.h2_sq))
    if feasible:
        radius = discrete_check(w["gp_check"], [flt.ss().real() for flt in second.filters], w["fs"],
                                margins=False)["spectral_radius"]
        coupled = coupled_radius(w["gp_check"], second.filters, w["fs"]) if radius < 1.0 else float("inf")
        feasible = bool(radius < 1.0 and coupled < COUPLED_RESOLUTION)
    return {"index": index, "theta_cost": float(np.sqrt(theta_exact.h2_sq)), "x_cost": r2.cost,
            "hinf_theta": theta_exact.z1_peak, "feasible": feasible, "filters": second.filters,
            "wall_s": time.perf_counter() - t0}


def siso_design(gp_design, gp_check, fs, orders: Orders, starts: int, jobs: int, seed: int, constraints: Constraints,
                max_iter: int, scheduler: str | None = None) -> list[dict]:
    """Every SISO start's result (see the module docstring), on ``jobs`` processes or a Dask ``scheduler``."""
    from .backends import run_tasks

    args = (gp_design, gp_check, fs, orders, constraints, max_iter, seed)
    return run_tasks(_init, args, _siso_start, range(starts), jobs=jobs, scheduler=scheduler)


def _theta_cost(gp_design, filters, constraints: Constraints) -> float:
    p = DesignProblem(gp_design, filters, GAMMA_OFF, f_grid=design_grid(), constraints=constraints, objective_output=0)
    return float(np.sqrt(p.exact(p.pack()).h2_sq))


def run_siso_mimo(config: str, starts: int, jobs: int, seed: int, out: str, fs: float = 1024.0,
                  force: bool = False, log=print, scheduler: str | None = None) -> dict:
    """``etiso siso-mimo``: both designs, their figures of merit, ``siso_mimo.json`` and ``siso_mimo.png``."""
    import json
    from pathlib import Path

    from offline_opt.atomic import write_text_atomic
    from offline_opt.config import ConfigError
    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import design_plants
    from offline_opt.plant.sampled_graph import SampledGraph

    out_dir = Path(out)
    targets = [out_dir / "siso_mimo.json", out_dir / "siso_mimo.png"]
    existing = [str(t) for t in targets if t.exists()]
    if existing and not force:
        raise FileExistsError(f"{', '.join(existing)} already exist(s) (pass --force to overwrite)")
    if starts < 1 or jobs < 1:
        raise ConfigError("--starts and --jobs: must be at least 1")
    cfg = load_configuration(config)
    sp = cfg.synthesis
    gp_design, gp = design_plants(cfg, fs)
    orders = Orders(**dataclasses.asdict(sp.orders))
    t0 = time.perf_counter()
    log(f"{cfg.name}: SISO ({starts} starts: theta loop for z1, then x for z2) ...")
    constraints = Constraints.of(sp)
    siso = siso_design(gp_design, gp, fs, orders, starts, jobs, seed, constraints, sp.max_iter, scheduler)
    log(f"{cfg.name}: MIMO ({starts} starts: z2 subject to ||z1||_inf < {sp.gamma_theta:g}) ...")
    mimo = synthesise(gp_design, orders, sp.gamma_theta, starts=starts, jobs=jobs, seed=seed,
                      constraints=constraints, max_iter=sp.max_iter, sampled=(gp, fs), scheduler=scheduler)
    good = [r for r in siso if r["feasible"]]
    if not good or mimo.best is None:
        raise RuntimeError(f"{cfg.name}: no feasible {'SISO' if not good else 'MIMO'} design in {starts} starts")
    best_siso = min(good, key=lambda r: r["theta_cost"])  # the SISO design is the best theta loop
    designs = {"SISO": best_siso["filters"], "MIMO": mimo.best.filters}
    f = np.logspace(-2, 2, 400)
    rows, curves = {}, {}
    for name, filters in designs.items():
        graph = SampledGraph(cfg, si_sos(gp, filters, fs), fs)
        asd = np.sqrt(graph.platform_psd(f))
        curves[name] = asd
        exact_x = mimo.best.cost if name == "MIMO" else best_siso["x_cost"]
        theta_cost = best_siso["theta_cost"] if name == "SISO" else _theta_cost(gp_design, filters, constraints)
        hinf = best_siso["hinf_theta"] if name == "SISO" else mimo.best.hinf_theta
        rows[name] = {"theta_h2_cost": theta_cost, "x_h2_cost": exact_x, "hinf_theta": hinf,
                      "theta_rms_rad": {"0.01-0.1 Hz": band_rms(f, asd[1], 0.01, 0.1),
                                        "0.1-1 Hz": band_rms(f, asd[1], 0.1, 1.0),
                                        "1-100 Hz": band_rms(f, asd[1], 1.0, 100.0)},
                      "x_rms_m": {"0.1-0.5 Hz": band_rms(f, asd[0], 0.1, 0.5), "0.01-100 Hz": band_rms(f, asd[0], 0.01, 100.0)}}
    open_loop = np.sqrt(graph.open_loop_psd(f))
    xi = {loop: graph.models.xi(loop, f) for loop in ("x", "theta")}
    doc = {"config": cfg.name, "orders": dataclasses.asdict(orders), "starts": starts, "seed": seed,
           "gamma_theta": sp.gamma_theta, "designs": rows, "wall_s": time.perf_counter() - t0,
           "siso_per_start": [{k: (v if not isinstance(v, float) or np.isfinite(v) else None)
                               for k, v in r.items() if k != "filters"} for r in siso],
           "mimo_costs_per_start": [r.cost if np.isfinite(r.cost) else None for r in mimo.starts],
           "mimo_feasible_per_start": [r.feasible for r in mimo.starts],
           # each MIMO start's origin: explorers, then hops around the best (multistart.synthesise)
           "mimo_origin_per_start": [r.origin for r in mimo.starts]}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(targets[0], json.dumps(doc, indent=1), overwrite=force)
    from offline_opt.plotting import plot_siso_mimo

    plot_siso_mimo(cfg.name, f, curves, open_loop, xi, targets[1], overwrite=force)
    for name, r in rows.items():
        log(f"  {name}: theta cost {r['theta_h2_cost']:.5g}, hinf_theta {r['hinf_theta']:.4g}, x cost "
            f"{r['x_h2_cost']:.5g}; theta RMS 0.01-0.1 Hz {r['theta_rms_rad']['0.01-0.1 Hz']:.3g} rad, "
            f"1-100 Hz {r['theta_rms_rad']['1-100 Hz']:.3g} rad; x RMS 0.1-0.5 Hz {r['x_rms_m']['0.1-0.5 Hz']:.3g} m")
    doc["written"] = [str(t) for t in targets]
    return doc
