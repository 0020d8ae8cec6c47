"""Soak: a long lockstep run of the composed graph, its memory over time, the residual and the bag.

    .venv/bin/python benchmarks/soak.py --config omnisens --filters out/demo-.../omnisens/design/filters.json \
        --duration 3600

Prints the resident memory of the `etiso sim` process every ``--every`` seconds of wall time, its growth
from the first sample taken after the start-up to the last (target: < 20 MB), the platform's x and theta
RMS in each tenth of the record (bounded: no window far above the others), and whether the bag holds
every sample of every topic (the counts in metadata.yaml against duration x fs), and what the garbage
collector did (realtime.QuietGC: its young and full collections and their longest pauses).  ``--mode realtime``
runs the graph on the wall clock, as a rig would for an hour; lockstep runs the same samples faster.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def rss_mib(pid: int) -> float:
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="omnisens")
    ap.add_argument("--filters", required=True, help="an optimised design's filters.json (etiso optimize)")
    ap.add_argument("--duration", type=float, default=3600.0, help="sim time, s")
    ap.add_argument("--fs", type=float, default=1024.0)
    ap.add_argument("--every", type=float, default=10.0, help="memory sample period, wall s")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    args = ap.parse_args(argv)
    from offline_opt.analysis.bag_io import SampleBlockParser, bag_info, stream_messages

    exe = Path(sys.executable).with_name("etiso")
    with tempfile.TemporaryDirectory(prefix="etiso-soak-") as tmp:
        bag = Path(tmp) / "bag"
        env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
        t0 = time.perf_counter()
        proc = subprocess.Popen([str(exe), "sim", args.config, "--filters", args.filters, "--duration",
                                 f"{args.duration:g}", "--fs", f"{args.fs:g}", "--bag", str(bag), "--json",
                                 "--mode", args.mode],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        samples = []
        while proc.poll() is None:
            samples.append((time.perf_counter() - t0, rss_mib(proc.pid)))
            time.sleep(args.every)
        out, err = proc.communicate()
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            print(err[-3000:], file=sys.stderr)
            return proc.returncode
        mem = [(t, m) for t, m in samples if np.isfinite(m) and t > 30.0]  # after the start-up
        import json

        from offline_opt.runtime.machine import machine_line

        report = json.JSONDecoder().raw_decode(out[out.index("{"):])[0]  # --json: the summary (indented)
        print(f"soak: {args.config}, {args.mode}, {args.duration:g} s of sim time at {args.fs:g} Hz in {wall:.0f} s wall "
              f"({args.duration / wall:.2f}x real time); {machine_line()}")
        gc_report = report.get("gc") or {}
        print(f"garbage collector: {gc_report.get('collections')} young collections (longest "
              f"{gc_report.get('max_pause_ms', float('nan')):.2f} ms), {gc_report.get('full_collections')} full ones "
              f"(longest {gc_report.get('max_full_pause_ms', float('nan')):.2f} ms)")
        if args.mode == "realtime":
            print(f"deadlines missed: {report.get('missed_deadlines')} of {report.get('samples')}; per-sample chain {report.get('chain_ms')}")
        for t, m in samples[:: max(1, len(samples) // 12)]:
            print(f"  t = {t:7.0f} s  RSS {m:7.1f} MiB")
        info = bag_info(bag)
        n = int(round(args.duration * args.fs))
        if len(mem) >= 2:
            growth = mem[-1][1] - mem[0][1]
            print(f"memory growth from {mem[0][0]:.0f} s to {mem[-1][0]:.0f} s: {growth:+.1f} MiB "
                  f"(peak {max(m for _t, m in mem):.1f} MiB)")
            # The DDS histories (KEEP_LAST, DATA_QOS.depth messages a writer and a reader) are allocated as
            # they fill: the block topics (the most samples a message) fill last, after depth x block / fs
            # of sim time.  Growth after that is what a longer run would add.
            from et_isolation_nodes.common import DATA_QOS

            # (a topic that never reaches the depth, the 1 Hz status, never fills: its whole record is small)
            block = max((n / count for _type, count in info["topics"].values() if count >= DATA_QOS.depth),
                        default=1.0)
            fill_wall = DATA_QOS.depth * block / args.fs / (args.duration / wall)
            steady = [(t, m) for t, m in mem if t >= fill_wall]
            if len(steady) >= 2:
                g = steady[-1][1] - steady[0][1]
                print(f"histories full after {DATA_QOS.depth * block / args.fs:.0f} s of sim time ({fill_wall:.0f} s wall); "
                      f"growth from then to the end ({steady[0][0]:.0f} s to {steady[-1][0]:.0f} s): {g:+.1f} MiB, "
                      f"range {min(m for _t, m in steady):.1f} to {max(m for _t, m in steady):.1f} MiB; "
                      f"target < 20 MB: {'met' if g < 20 else 'NOT met'}")
            half = [(t, m) for t, m in mem if t >= mem[-1][0] / 2]
            print(f"memory growth over the second half ({half[0][0]:.0f} s to {half[-1][0]:.0f} s): "
                  f"{half[-1][1] - half[0][1]:+.1f} MiB")
        for topic, (_type, count) in sorted(info["topics"].items()):
            print(f"  {topic}: {count} messages")
        parser, blocks = SampleBlockParser(), []
        for _topic, _t, raw in stream_messages(bag, {"/platform/motion"}):  # one chunk in memory at a time
            blocks.append(np.array(parser.parse(raw)[4]))
        data = np.concatenate(blocks)
        plat = {"x": data[:, 0], "theta": data[:, 1]}
        complete = plat["x"].size == n
        print(f"bag complete: /platform/motion has {plat['x'].size} of {n} samples: {'yes' if complete else 'NO'}")
        for ch in ("x", "theta"):
            parts = np.array_split(plat[ch][int(10 * args.fs):], 10)
            rms = np.array([np.sqrt(np.mean((p - p.mean()) ** 2)) for p in parts])
            print(f"  {ch} RMS per tenth: " + ", ".join(f"{r:.3g}" for r in rms)
                  + f"; largest / median {rms.max() / np.median(rms):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
