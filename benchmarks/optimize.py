"""Benchmark: 30 seeded starts per configuration on 2 processes; wall time, evaluations per second, spread.

Run:  .venv/bin/python benchmarks/optimize.py [--starts 30] [--jobs 2] [--out DIR]
The target (issue: multi-scale optimiser) is <= 60 s per configuration on this 2-core machine.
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
    args = ap.parse_args()
    from offline_opt.optimize import DesignRejected, run_optimize

    out_root = Path(args.out or tempfile.mkdtemp(prefix="etiso-bench-"))
    for name in ("omnisens", "brs_t360"):
        t0 = time.perf_counter()
        try:
            s = run_optimize(name, args.starts, args.jobs, args.seed, str(out_root / name), 1024.0, True, quiet=True)
            status = "exported"
            wall, evals = s["synthesis_wall_s"], s["evaluations"]
            spread = s["cost_spread"]
            extra = (f"h2_cost {s['h2_cost']:.5g} hinf_theta {s['hinf_theta']:.4g}; feasible {s['feasible_starts']}/"
                     f"{s['starts']}; cost min/median/max {spread['min']:.4g}/{spread['median']:.4g}/{spread['max']:.4g}; "
                     f"whole command {time.perf_counter() - t0:.1f} s (plant, synthesis, checks, bounds, export)")
            if s.get("riccati_h2_cost"):
                extra += f"; full-order H2 infimum {s['riccati_h2_cost']:.5g} (ours {s['h2_cost'] / s['riccati_h2_cost']:.3g}x)"
            if s.get("riccati_x_loop_h2_cost"):
                extra += (f", x loop with our theta loop {s['riccati_x_loop_h2_cost']:.5g} "
                          f"({s['h2_cost'] / s['riccati_x_loop_h2_cost']:.3g}x)")
        except DesignRejected as exc:
            status, wall, evals, extra = "rejected", time.perf_counter() - t0, float("nan"), str(exc)
        print(f"{name}: {status}; synthesis wall {wall:.1f} s (target 60 s); "
              f"{evals / wall if evals == evals else float('nan'):.1f} evaluations/s; {extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
