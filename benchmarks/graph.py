"""Benchmark: the ROS 2 graph's lockstep speed and its realtime limit, composed and with --processes.

Run:  .venv/bin/python benchmarks/graph.py [--config omnisens] [--lockstep-s 20] [--realtime-s 60] [--repeats 3]
                                          [--skip-realtime] [--profile] [--rt-priority N]

* lockstep: sim-seconds per wall-second at 1024 Hz (median of --repeats runs),
  composed with in-process delivery, composed with every message on DDS (the
  ratio of the two in one run), and with --processes; goals >= 10x composed,
  >= 3x with --processes.
* realtime: for fs in 256, 512, 1024, 2048, 4096 Hz, the missed deadlines over
  --realtime-s of wall time and the cycle latency (p50, p99, p99.9, max); the
  highest fs with none.  Goals: 1024 Hz composed, 512 Hz with --processes.
* --rt-priority N: every realtime run asks for SCHED_FIFO at N (the policy it got is printed); lockstep
  runs do not (a busy SCHED_FIFO loop starves the threads it waits on).
* --profile: where a composed lockstep run's time goes (cProfile, top 20 by own time).

The filters are each configuration's nominal design (offline_opt.export.nominal), so
the benchmark does not depend on an optimiser run.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="omnisens")
    ap.add_argument("--lockstep-s", type=float, default=20.0)
    ap.add_argument("--realtime-s", type=float, default=60.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-realtime", action="store_true")
    ap.add_argument("--skip-lockstep", action="store_true")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--rt-priority", type=int, help="SCHED_FIFO priority for the realtime runs (refused: said, run on)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from et_isolation_nodes.sim import run_sim
    from offline_opt.export.nominal import nominal_filters_document

    tmp = Path(tempfile.mkdtemp(prefix="etiso-graph-bench-"))
    counter = iter(range(10**6))
    filter_files: dict[float, Path] = {}

    def filters_at(fs):
        if fs not in filter_files:  # the filters are discretised at the node's rate
            path = tmp / f"filters_{int(fs)}.json"
            path.write_text(json.dumps(nominal_filters_document(args.config, fs)))
            filter_files[fs] = path
        return filter_files[fs]

    def run(**kw):
        fs = kw.pop("fs", 1024.0)
        return run_sim(args.config, str(filters_at(fs)), fs=fs, seed=0, bag=str(tmp / f"bag{next(counter)}"), **kw)

    print(f"graph benchmark, {args.config}, nominal filters; {os.cpu_count()} cores; "
          f"rt-priority {args.rt_priority or 'not asked'}")
    lockstep = {"composed": ({"intra_process": True}, "composed, in-process delivery", 10, 30),
                "dds": ({"intra_process": False}, "composed, every message on DDS", None, None),
                "processes": ({"processes": True}, "--processes", 3, 5)}
    for key in (() if args.skip_lockstep else lockstep):
        kw, label, goal, moon = lockstep[key]
        speeds = [run(duration=args.lockstep_s, **kw)["speed_sim_per_wall"]
                  for _ in range(args.repeats)]
        target = f"goal >= {goal}x, moonshot >= {moon}x" if goal else "the old path, for the ratio"
        print(f"lockstep 1024 Hz {label}: median {statistics.median(speeds):.2f}x real time "
              f"(runs: {', '.join(f'{s:.2f}' for s in speeds)}; {target})", flush=True)
    if not args.skip_realtime:
        for processes in (False, True):
            best, clean = None, True
            for fs in (256.0, 512.0, 1024.0, 2048.0, 4096.0):
                try:
                    r = run(duration=args.realtime_s, fs=fs, mode="realtime", processes=processes,
                            rt_priority=args.rt_priority)
                except RuntimeError as exc:  # the nominal design unstable when sampled at this rate
                    print(f"realtime {fs:6.0f} Hz: not run: {exc}", flush=True)
                    continue
                lat = r["latency_ms"]
                sched = r.get("scheduling") or {}
                lat_text = (f"latency median {lat['median']:.3f} ms p99 {lat['p99']:.3f} ms p99.9 {lat['p99.9']:.3f} ms "
                            f"max {lat['max']:.3f} ms" if lat["median"] is not None else "no command in")
                print(f"realtime {'processes' if processes else 'composed '} {fs:6.0f} Hz: missed {r['missed_deadlines']}"
                      f" of {r['samples']}; {lat_text}; {sched.get('policy')}"
                      + (f"; stopped early: {r['error']}" if r.get("error") else ""), flush=True)
                clean = clean and r["missed_deadlines"] == 0 and not r.get("error")
                best = fs if clean else best
                if r.get("error"):  # fell behind: a higher rate will too
                    break
            goal, moon = ("512", "1024") if processes else ("1024", "4096")
            print(f"realtime {'processes' if processes else 'composed '}: highest fs with no missed deadline in "
                  f"{args.realtime_s:g} s: {best if best else 'none of 256-4096'} Hz (goal {goal} Hz, moonshot {moon} Hz)",
                  flush=True)
    if args.profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.enable()
        run(duration=args.lockstep_s)
        prof.disable()
        print("profile of a composed lockstep run (top 20 by own time):")
        pstats.Stats(prof).sort_stats("tottime").print_stats(20)
    return 0


if __name__ == "__main__":
    sys.exit(main())
