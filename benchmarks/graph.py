"""Benchmark: the ROS 2 graph's lockstep speed and its realtime misses beside the machine's floor.

Run:  .venv/bin/python benchmarks/graph.py [--config omnisens] [--lockstep-s 20] [--realtime-s 30] [--repeats 3]
                                          [--pairs 5] [--sweep] [--chain] [--skip-realtime] [--skip-lockstep]
                                          [--profile [--profile-out F]] [--rt-priority N]
                                          [--shared-process] [--cpus C]

* lockstep: sim-seconds per wall-second at 1024 Hz (median of --repeats runs),
  composed with in-process delivery, composed with every message on DDS (the
  ratio of the two in one run), and with --processes; goals >= 10x composed,
  >= 3x with --processes.  Each run is an ``etiso sim --json`` of its own, as a user runs it
  (``--shared-process``: all in this process, as the benchmark ran them before 2026-12-18, when the
  second and third were the slower); ``--cpus C``: their CPU affinity, as ``etiso sim --cpus``.
* realtime, paired (issue 25): ``--pairs`` rounds of the bare periodic loop (benchmarks/floors.py: C,
  sleeping to absolute deadlines, doing nothing) for --realtime-s at the rate, then the graph for
  --realtime-s at that rate: composed at 1024 Hz, --processes at 512 Hz.  Each round's figure is the graph's
  missed deadlines over the bare loop's late wake-ups (more than one period late); the medians over the
  rounds are the figures (goals <= 1.2x composed, <= 2x with --processes).  Composed runs also give each
  sample's whole chain, timed around its grant (median, p99).
* --sweep: for fs in 256 ... 4096 Hz, the missed deadlines and the cycle latency (p50, p99, p99.9, max),
  each beside a bare loop at that rate.
* --chain: where a composed realtime run's per-sample chain goes: each in-process subscriber's callback on
  each topic, timed on the bus (mean us a sample), and the recorder's encoding.
* --rt-priority N: every realtime run asks for SCHED_FIFO at N (the policy it got is printed); lockstep
  runs do not (a busy SCHED_FIFO loop starves the threads it waits on).
* --profile: where a composed lockstep run's time goes (cProfile, top 20 by own time; --profile-out F keeps
  the whole profile for pstats).

Every run prints the machine (CPU model, cores, kernel) first.  The filters are each configuration's
nominal design (offline_opt.export.nominal), so the benchmark does not depend on an optimiser run.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # floors.py


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="omnisens")
    ap.add_argument("--lockstep-s", type=float, default=20.0)
    ap.add_argument("--realtime-s", type=float, default=30.0)
    ap.add_argument("--pairs", type=int, default=5, help="rounds of (bare loop, graph) for the realtime figures")
    ap.add_argument("--sweep", action="store_true", help="also the realtime misses at 256 ... 4096 Hz")
    ap.add_argument("--chain", action="store_true", help="the per-sample chain split by subscriber")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-realtime", action="store_true")
    ap.add_argument("--skip-lockstep", action="store_true")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--profile-out", default="", help="with --profile: write the whole profile to this file")
    ap.add_argument("--rt-priority", type=int, help="SCHED_FIFO priority for the realtime runs (refused: said, run on)")
    ap.add_argument("--shared-process", action="store_true",
                    help="the lockstep runs one after the other in this process (default: each its own `etiso sim`)")
    ap.add_argument("--cpus", default="", help="the lockstep runs' CPU affinity, as `etiso sim --cpus` (e.g. 1)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from et_isolation_nodes.sim import run_sim
    from floors import bare_loop, floor_text, ratio
    from offline_opt.export.nominal import nominal_filters_document
    from offline_opt.runtime.machine import machine_line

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

    def run_fresh(duration, intra_process=True, processes=False):
        """One lockstep run as a user starts it: `etiso sim --json` in a process of its own.  In one process,
        the second and third runs were 20 % slower than the first (8.0x against 10.5x, 2026-12-18)."""
        cmd = [sys.executable, "-m", "offline_opt.cli", "sim", args.config, "--filters", str(filters_at(1024.0)),
               "--duration", str(duration), "--fs", "1024", "--seed", "0", "--bag", str(tmp / f"bag{next(counter)}"),
               "--json", *(["--no-intra-process"] if not intra_process else []),
               *(["--processes"] if processes else []), *(["--cpus", args.cpus] if args.cpus else [])]
        res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp)
        if res.returncode != 0:
            raise SystemExit(f"etiso sim failed:\n{res.stderr[-3000:]}")
        lines = res.stdout.splitlines()
        return json.loads("\n".join(lines[lines.index("{"):]))

    print(f"graph benchmark, {args.config}, nominal filters; {machine_line()}; "
          f"rt-priority {args.rt_priority or 'not asked'}", flush=True)
    lockstep = {"composed": ({"intra_process": True}, "composed, in-process delivery", 10, 30),
                "dds": ({"intra_process": False}, "composed, every message on DDS", None, None),
                "processes": ({"processes": True}, "--processes", 3, 5)}
    for key in (() if args.skip_lockstep else lockstep):
        kw, label, goal, moon = lockstep[key]
        one = run if args.shared_process else run_fresh
        speeds = [one(duration=args.lockstep_s, **kw)["speed_sim_per_wall"]
                  for _ in range(args.repeats)]
        target = f"goal >= {goal}x, moonshot >= {moon}x" if goal else "the old path, for the ratio"
        how = ("one process for all runs" if args.shared_process else "each run its own `etiso sim`") + (
            f", CPUs {args.cpus}" if args.cpus else "")
        print(f"lockstep 1024 Hz {label} ({how}): median {statistics.median(speeds):.2f}x real time "
              f"(runs: {', '.join(f'{s:.2f}' for s in speeds)}; {target})", flush=True)
    def realtime(fs, processes):
        try:
            return run(duration=args.realtime_s, fs=fs, mode="realtime", processes=processes,
                       rt_priority=args.rt_priority)
        except RuntimeError as exc:  # the nominal design unstable when sampled at this rate
            print(f"realtime {fs:6.0f} Hz: not run: {exc}", flush=True)
            return None

    def realtime_text(r):
        lat = r["latency_ms"]
        text = (f"missed {r['missed_deadlines']} of {r['samples']}; latency median {lat['median']:.3f} ms p99 "
                f"{lat['p99']:.3f} ms max {lat['max']:.1f} ms" if lat["median"] is not None else "no command in")
        if r.get("chain_ms"):
            c = r["chain_ms"]
            text += f"; chain median {c['median']:.3f} ms p99 {c['p99']:.3f} ms"
        sched = r.get("scheduling") or {}
        return text + f"; {sched.get('policy')}" + (f"; stopped early: {r['error']}" if r.get("error") else "")

    if not args.skip_realtime:
        goals = {False: (1024.0, 1.2, 1.05), True: (512.0, 2.0, 1.2)}
        for processes, (fs, goal, moon) in goals.items():
            label = "--processes" if processes else "composed"
            ratios, chains = [], []
            for round_ in range(1, args.pairs + 1):
                floor = bare_loop(fs, args.realtime_s)
                r = realtime(fs, processes)
                if r is None:
                    break
                ratios.append(ratio(r["missed_deadlines"], floor["late"]))
                if r.get("chain_ms"):
                    chains.append(r["chain_ms"]["median"])
                print(f"realtime {label} {fs:g} Hz, round {round_}, {args.realtime_s:g} s each:\n  {floor_text(floor)}\n"
                      f"  graph: {realtime_text(r)}\n  missed / bare loop late: {ratios[-1]:.2f}x", flush=True)
            if ratios:
                chain_text = (f"; per-sample chain median {statistics.median(chains):.3f} ms (rounds: "
                              f"{', '.join(f'{c:.3f}' for c in chains)}; goal <= 0.3 ms, moonshot 0.1 ms)" if chains else "")
                print(f"realtime {label} {fs:g} Hz, median of {len(ratios)}: missed / bare loop late "
                      f"{statistics.median(ratios):.2f}x (rounds: {', '.join(f'{x:.2f}' for x in ratios)}; goal <= "
                      f"{goal:g}x, moonshot {moon:g}x){chain_text}", flush=True)
    if args.sweep:
        for processes in (False, True):
            for fs in (256.0, 512.0, 1024.0, 2048.0, 4096.0):
                floor = bare_loop(fs, args.realtime_s)
                r = realtime(fs, processes)
                if r is None:
                    continue
                print(f"sweep {'processes' if processes else 'composed '} {fs:6.0f} Hz: {realtime_text(r)}; "
                      f"{floor_text(floor)}; ratio {ratio(r['missed_deadlines'], floor['late']):.2f}x", flush=True)
                if r.get("error"):  # fell behind: a higher rate will too
                    break
    if args.chain:
        chain_split(run, args.realtime_s)
    if args.profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.enable()
        run(duration=args.lockstep_s)
        prof.disable()
        print("profile of a composed lockstep run (top 20 by own time):")
        pstats.Stats(prof).sort_stats("tottime").print_stats(20)
        if args.profile_out:
            prof.dump_stats(args.profile_out)
            print(f"the whole profile: {args.profile_out} (pstats)")
    return 0


def chain_split(run, duration_s: float) -> None:
    """A composed realtime run at 1024 Hz with every bus callback timed: mean us a sample per subscriber."""
    import time

    from et_isolation_nodes import intra_process

    spent: dict[str, float] = {}

    class TimedBus(intra_process.Bus):
        # Each subscriber's callback and each serialisation timed on its own: delivery is breadth-first (a
        # callback that publishes only queues), so a callback's time is its own work.
        def subscribe(self, topic, callback, raw=False):
            name = f"{topic} -> {getattr(callback, '__qualname__', repr(callback)).split('.<locals>')[0]}"
            super().subscribe(topic, timed(name, callback), raw)

        def publish(self, topic, msg, raw_of, release=None):
            super().publish(topic, msg, raw_of and timed(f"{topic} encode (CDR)", raw_of), release)

    def timed(name, fn):
        clock = time.perf_counter

        def call(arg):
            t0 = clock()
            out = fn(arg)
            spent[name] = spent.get(name, 0.0) + clock() - t0
            return out

        return call

    real_bus = intra_process.Bus
    intra_process.Bus = TimedBus
    try:
        r = run(duration=duration_s, fs=1024.0, mode="realtime")
    finally:
        intra_process.Bus = real_bus
    n = r["commands"]
    chain = r.get("chain_ms") or {}
    print(f"per-sample chain, composed realtime 1024 Hz, {duration_s:g} s ({n} samples, timed on the bus): "
          f"median {chain.get('median', float('nan')):.3f} ms, p99 {chain.get('p99', float('nan')):.3f} ms "
          f"(the timing adds to it); mean us a sample by subscriber:")
    for name, total in sorted(spent.items(), key=lambda kv: -kv[1]):
        print(f"  {1e6 * total / n:8.1f} us  {name}")
    print(f"  {1e6 * sum(spent.values()) / n:8.1f} us  all callbacks", flush=True)


if __name__ == "__main__":
    sys.exit(main())
