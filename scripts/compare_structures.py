"""The design structures side by side, on the platform the node graph simulates (docs/coupled.md).

For each configuration and each structure: synthesise (``--starts`` seeded starts, the configuration's
orders and gamma_theta; a start counts only if it is stable on the coupled ISI of the node graph, sampled
at ``--fs``), then predict the best design's platform motion with the sampled graph
(offline_opt.plant.sampled_graph, the model the bags agree with to +-0.5 dB) and set it beside the
coupled ISI's physical xi and open loop, per band.

Structures (synthesis options):

* ``paper``: the paper's P (Appendix C): the ISI's diagonal, no tilt subtraction, no actuator decoupling;
* ``coupled``: P holds the coupled ISI and the correlated ground in the displacement sensors;
* ``coupled+decoupling``: and the actuators act in the ISI's static Cartesian basis;
* ``coupled+tilt``: and the horizontal inertial sensor is corrected by T times the tilt sensor;
* ``coupled+both``: both (what the shipped configurations use).

Usage::

    python scripts/compare_structures.py --starts 4 --seed 0 --out out

writes ``out/structures-<UTC time>/structures.json`` and ``structures.md`` (a new folder every run) and
prints the table.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STRUCTURES = {
    "paper": {"design_plant": "diagonal", "tilt_subtraction": False, "actuator_decoupling": False},
    "coupled": {"design_plant": "coupled", "tilt_subtraction": False, "actuator_decoupling": False},
    "coupled+decoupling": {"design_plant": "coupled", "tilt_subtraction": False, "actuator_decoupling": True},
    "coupled+tilt": {"design_plant": "coupled", "tilt_subtraction": True, "actuator_decoupling": False},
    "coupled+both": {"design_plant": "coupled", "tilt_subtraction": True, "actuator_decoupling": True},
}
CONFIGS = ("omnisens", "brs_t360")


def configuration(name: str, options: dict):
    from offline_opt.models.configuration import load_configuration

    cfg = load_configuration(name)
    return dataclasses.replace(cfg, synthesis=dataclasses.replace(cfg.synthesis, **options))


def graph_figures(cfg, sos: dict, fs: float) -> dict:
    """Band RMS of the sampled graph's platform motion, open loop and the coupled physical xi (SI)."""
    from offline_opt.models.noise_models import NoiseModels
    from offline_opt.models.spectra import PLATFORM_BANDS, band_rms_of
    from offline_opt.plant.sampled_graph import SampledGraph

    graph = SampledGraph(cfg, sos, fs)
    models = NoiseModels(cfg)
    out = {}
    for i, loop in enumerate(("x", "theta")):
        closed = band_rms_of(lambda f: np.sqrt(graph.platform_psd(f)[i]), PLATFORM_BANDS)
        open_ = band_rms_of(lambda f: np.sqrt(graph.open_loop_psd(f)[i]), PLATFORM_BANDS)
        xi = band_rms_of(lambda f: models.xi(loop, f, coupled=True, weighted=False), PLATFORM_BANDS)
        out[loop] = {band: {"closed": closed[band], "open": open_[band], "xi": xi[band],
                            "over_xi": closed[band] / xi[band], "over_open": closed[band] / open_[band]}
                     for band in PLATFORM_BANDS}
    return out


def study(name: str, structure: str, starts: int, seed: int, fs: float, jobs: int) -> dict:
    from offline_opt.plant.genplant import design_plants
    from offline_opt.synthesis.multistart import Orders, synthesise
    from offline_opt.synthesis.objective import Constraints, si_sos

    cfg = configuration(name, STRUCTURES[structure])
    gp_design, gp = design_plants(cfg, fs)
    t0 = time.perf_counter()
    res = synthesise(gp_design, Orders(**dataclasses.asdict(cfg.synthesis.orders)), cfg.synthesis.gamma_theta,
                     starts=starts, jobs=jobs, seed=seed, constraints=Constraints.of(cfg.synthesis),
                     max_iter=cfg.synthesis.max_iter, sampled=(gp, fs))
    row = {"config": name, "structure": structure, "options": STRUCTURES[structure], "starts": starts, "seed": seed,
           "wall_s": time.perf_counter() - t0, "feasible_starts": sum(r.feasible for r in res.starts),
           "per_start": [{"cost": r.cost if np.isfinite(r.cost) else None, "hinf_theta": r.hinf_theta,
                          "graph_radius": r.discrete_radius if np.isfinite(r.discrete_radius) else None,
                          "feasible": r.feasible} for r in res.starts]}
    if res.best is None:
        return row | {"best": None}
    best = res.best
    row["best"] = {"start": best.index, "h2_cost": best.cost, "hinf_theta": best.hinf_theta,
                   "graph_radius": best.discrete_radius,
                   "graph": graph_figures(cfg, si_sos(gp, res.filters, fs), fs)}
    return row


def table(rows: list[dict]) -> str:
    lines = ["| config | structure | feasible / starts | h2_cost (own P) | hinf_theta | x 0.01-0.1 / xi | "
             "x 0.1-0.5 / xi | x 0.1-0.5 / open | x 0.5-5 / xi | theta 0.1-0.5 / xi | x 0.1-0.5 RMS (m) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        head = f"| {r['config']} | {r['structure']} | {r['feasible_starts']} / {r['starts']} | "
        b = r["best"]
        if b is None:
            reached = [s for s in r["per_start"] if s["graph_radius"] is not None]
            why = ("every start unstable on the graph (radius " + ", ".join(f"{s['graph_radius']:.7f}" for s in reached)
                   + ")") if reached else "no start met gamma_theta with a stable loop"
            lines.append(head + f"- | - | {why} | | | | | |")
            continue
        g = b["graph"]
        lines.append(head + f"{b['h2_cost']:.4g} | {b['hinf_theta']:.3g} | {g['x']['0.01-0.1']['over_xi']:.3g} | "
                     f"{g['x']['0.1-0.5']['over_xi']:.3g} | {g['x']['0.1-0.5']['over_open']:.3g} | "
                     f"{g['x']['0.5-5']['over_xi']:.3g} | {g['theta']['0.1-0.5']['over_xi']:.3g} | "
                     f"{g['x']['0.1-0.5']['closed']:.3e} |")
    ratio = {}
    for s in STRUCTURES:
        best = {r["config"]: r["best"] for r in rows if r["structure"] == s}
        if all(best.get(c) for c in CONFIGS):
            ratio[s] = best["brs_t360"]["graph"]["x"]["0.1-0.5"]["closed"] / best["omnisens"]["graph"]["x"]["0.1-0.5"]["closed"]
    lines += ["", "BRS-T360 / OmniSens, graph-predicted platform x RMS over 0.1-0.5 Hz: "
              + ", ".join(f"{s} {v:.3g}" for s, v in ratio.items())]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--fs", type=float, default=1024.0)
    ap.add_argument("--out", default="out")
    ap.add_argument("--structures", nargs="*", default=list(STRUCTURES), choices=list(STRUCTURES))
    ap.add_argument("--configs", nargs="*", default=list(CONFIGS), choices=list(CONFIGS))
    args = ap.parse_args(argv)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    out = Path(args.out) / f"structures-{stamp}"
    out.mkdir(parents=True, exist_ok=False)
    rows = []
    for name in args.configs:
        for s in args.structures:
            print(f"{name} {s} ...", flush=True)
            rows.append(study(name, s, args.starts, args.seed, args.fs, args.jobs))
            b = rows[-1]["best"]
            print(f"  {rows[-1]['wall_s']:.0f} s, feasible {rows[-1]['feasible_starts']}/{args.starts}"
                  + (f", h2_cost {b['h2_cost']:.4g}, x 0.1-0.5 Hz / xi {b['graph']['x']['0.1-0.5']['over_xi']:.3g}"
                     if b else ""), flush=True)
            (out / "structures.json").write_text(json.dumps(rows, indent=1))
    text = (f"Structures compared: {args.starts} starts, seed {args.seed}, fs {args.fs:g} Hz "
            f"(`python scripts/compare_structures.py --starts {args.starts} --seed {args.seed}`).\n"
            "Band figures: the sampled node graph's prediction of the platform RMS, over the coupled ISI's "
            "physical xi (that structure's) and over the open loop.\n\n" + table(rows) + "\n")
    (out / "structures.md").write_text(text)
    print(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
