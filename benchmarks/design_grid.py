"""Benchmark: the design on any machine. `etiso optimize` over OpenBLAS core types x seeds, one table.

Run:  .venv/bin/python benchmarks/design_grid.py [--configs omnisens brs_t360] [--cores Haswell Sandybridge Prescott]
                                                 [--seeds 0 1 2] [--starts 4] [--jobs 2] [--no-shipped-start]
                                                 [--out DIR]

Each cell is the real command, `etiso optimize CONFIG --starts 4 --jobs 2 --seed S`, in a subprocess whose
OPENBLAS_CORETYPE selects other BLAS kernels (other bits in every product and factorisation), as another
x86 machine would.  Per configuration it prints each run (exported or rejected, the in-band h2_cost, feasible
starts, the worst closed/open band of the high-frequency rule, xi_log_ratio theta and x, the synthesis
wall) and the grid's figures against the goals of the design-on-any-machine issue: runs that export (9/9),
in-band cost worst / best (<= 1.05), high-frequency rule (<= 2), xi_log_ratio theta (<= 3).
``--no-shipped-start``: start 0 from the nominal design (random starts alone).
The CPU model and core count are printed first.  The bounds and fits come from the on-disk cache
(``ETISO_CACHE_DIR``) after the first run.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from offline_opt.runtime.machine import cpu_model  # noqa: E402


def run_cell(config: str, core: str, seed: int, starts: int, jobs: int, out: Path, shipped: bool) -> dict:
    env = dict(os.environ, OPENBLAS_CORETYPE=core)
    cmd = [str(ROOT / ".venv" / "bin" / "etiso"), "optimize", config, "--starts", str(starts), "--jobs", str(jobs),
           "--seed", str(seed), "--out", str(out), "--quiet"] + ([] if shipped else ["--no-shipped-start"])
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        return {"exported": False, "code": proc.returncode, "why": (proc.stderr.strip().splitlines() or [""])[-1][:200],
                "wall_s": wall}
    s = json.loads((out / "summary.json").read_text())
    return {"exported": True, "h2_cost": s["h2_cost"], "feasible": s["feasible_starts"], "starts": s["starts"],
            "hf_worst": max(s["high_frequency_rule"]["worst"].values()), "xi_theta": s["xi_log_ratio"]["theta"],
            "xi_x": s["xi_log_ratio"]["x"], "paper_weight": s["h2_cost_paper_weight"],
            "synthesis_wall_s": s["synthesis_wall_s"], "best_start": s["best_start"], "wall_s": wall,
            "h2_method": s.get("h2_cost_method")}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--configs", nargs="+", default=["omnisens", "brs_t360"])
    ap.add_argument("--cores", nargs="+", default=["Haswell", "Sandybridge", "Prescott"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-shipped-start", action="store_true")
    ap.add_argument("--out", default=None, help="folder for the runs and grid.json (default: a temporary one)")
    args = ap.parse_args()
    out_root = Path(args.out or tempfile.mkdtemp(prefix="etiso-grid-"))
    print(f"CPU: {cpu_model()}, {os.cpu_count()} cores; {args.starts} starts, {args.jobs} jobs; "
          f"start 0: {'nominal' if args.no_shipped_start else 'the shipped warm start'}")
    grid = {}
    for config in args.configs:
        rows = []
        print(f"\n{config}\n| core | seed | exported | h2_cost (in band) | feasible | hf worst | xi_log_ratio theta / x "
              f"| paper-weight cost | synthesis s |\n|---|---|---|---|---|---|---|---|---|")
        for core in args.cores:
            for seed in args.seeds:
                r = run_cell(config, core, seed, args.starts, args.jobs, out_root / f"{config}_{core}_{seed}",
                             not args.no_shipped_start)
                r.update(core=core, seed=seed)
                rows.append(r)
                if r["exported"]:
                    print(f"| {core} | {seed} | yes | {r['h2_cost']:.5g} | {r['feasible']}/{r['starts']} | "
                          f"{r['hf_worst']:.3f} | {r['xi_theta']:.3f} / {r['xi_x']:.3f} | {r['paper_weight']:.5g} | "
                          f"{r['synthesis_wall_s']:.1f} |", flush=True)
                else:
                    print(f"| {core} | {seed} | **no** (exit {r['code']}) | {r['why']} | | | | | |", flush=True)
        ok = [r for r in rows if r["exported"]]
        costs = [r["h2_cost"] for r in ok]
        summary = {"exported": f"{len(ok)}/{len(rows)}",
                   "cost_worst_over_best": max(costs) / min(costs) if costs else None,
                   "hf_worst": max((r["hf_worst"] for r in ok), default=None),
                   "xi_theta_worst": max((r["xi_theta"] for r in ok), default=None),
                   "synthesis_wall_median_s": sorted(r["synthesis_wall_s"] for r in ok)[len(ok) // 2] if ok else None}
        print(f"{config}: exported {summary['exported']} (goal 9/9); in-band cost worst/best "
              f"{summary['cost_worst_over_best'] or float('nan'):.4f} (goal <= 1.05, moonshot 1.01); high-frequency "
              f"rule worst {summary['hf_worst'] or float('nan'):.3f} (goal <= 2); xi_log_ratio theta worst "
              f"{summary['xi_theta_worst'] or float('nan'):.3f} (goal <= 3)")
        grid[config] = {"rows": rows, "summary": summary}
    (out_root / "grid.json").write_text(json.dumps({"cpu": cpu_model(), "cores": os.cpu_count(), "grid": grid}, indent=1))
    print(f"\nwrote {out_root / 'grid.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
