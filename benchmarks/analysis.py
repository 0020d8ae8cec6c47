"""Benchmark: `etiso analyze` on a synthetic bag of every channel the graph records.

Writes a bag as the recorder would (rosbags, MCAP, the OmniSens graph's
topics and message sizes: ground in blocks of 32 samples; platform, HoQI,
OmniSens and command one sample per message; the controller's status once a
second), with seeded noise in place of physics, and
times `etiso analyze` on it as a separate process (imports included), with its
peak resident memory.  Two lengths, so that memory that grows with the record
shows.  The agreement figures are meaningless here (the data are not the
graph's); only time and memory are measured.

    .venv/bin/python benchmarks/analysis.py                 # 1 h and 6 min at 1024 Hz
    .venv/bin/python benchmarks/analysis.py --hours 0.1 --repeats 3

Target (issue 5): one hour at 1024 Hz in under 10 s, memory independent of the length.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TOPICS = {  # topic -> (channels, units)
    "/ground/motion": (("x", "theta"), ("m", "rad")),
    "/platform/motion": (("x", "theta"), ("m", "rad")),
    "/sensors/hoqi": (("x", "theta"), ("m", "rad")),
    "/sensors/omnisens": (("x", "theta"), ("m", "rad")),
    "/controller/command": (("force_x", "torque_y"), ("N", "N*m")),
}


#: A start-up ring on the platform's x (and the sensors' that see it): 0.5 Hz, 1e4 times the noise, decaying in
#: 5 s.  Its measured end (about 40 s) is later than the nominal design's modes' rule (26 s), so the analysis
#: takes its first segments out after the pass, as it does on a graph's bag: the path timed is the real one.
STARTUP_X_M, STARTUP_DECAY_S = 1.0e-5, 5.0
STARTUP_TOPICS = ("/platform/motion", "/sensors/hoqi", "/sensors/omnisens")


def write_bag(path: Path, seconds: float, fs: float, filters: Path, seed: int = 0, block: int = 0) -> int:
    """The graph's record: ground in blocks of 32 samples, platform, sensors and command one sample per
    message (the loop advances a sample at a time), the status once a second; a start-up ring on x.  ``block`` > 0 puts every
    topic in blocks of that many samples instead (a cheaper record than the graph writes).

    One message per topic is serialised by rosbags; the others are that message with its stamp, index
    and samples patched in (their CDR layout is fixed), which is what makes an hour writable in minutes.
    """
    import struct

    from rosbags.rosbag2 import StoragePlugin, Writer

    from offline_opt.analysis.bag_io import typestore_with_schema

    store = typestore_with_schema()
    Block = store.types["msgs_schema/msg/SampleBlock"]
    Status = store.types["msgs_schema/msg/ControllerStatus"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    rng = np.random.default_rng(seed)
    n = int(round(seconds * fs))
    marker = 0x1122334455667788

    def template(channels, units, m):
        msg = Block(header=Header(stamp=Time(sec=0, nanosec=0), frame_id="bench"), first_index=marker,
                    sample_rate_hz=fs, channels=list(channels), units=list(units), samples_per_channel=m,
                    data=np.zeros(2 * m))
        raw = bytearray(store.serialize_cdr(msg, "msgs_schema/msg/SampleBlock"))
        return raw, raw.index(struct.pack("<Q", marker))

    run_info = json.dumps({"config": "omnisens", "filters": str(filters), "fs_hz": fs, "seed": seed,
                           "mode": "lockstep", "synthetic": True})
    written = 0
    scale = {"/controller/command": 1e-3}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as wr:
        wr.set_custom_data("et_isolation.run", run_info)
        conns = {t: wr.add_connection(t, "msgs_schema/msg/SampleBlock", typestore=store) for t in TOPICS}
        status_conn = wr.add_connection("/controller/status", "msgs_schema/msg/ControllerStatus", typestore=store)
        sizes = {t: block or (32 if t == "/ground/motion" else 1) for t in TOPICS}
        templates = {}
        for first in range(0, n, 32):
            values = {t: rng.standard_normal((min(32, n - first), 2)) * scale.get(t, 1e-9) for t in TOPICS}
            t_s = (first + np.arange(min(32, n - first))) / fs
            if t_s[0] < 30 * STARTUP_DECAY_S:
                for topic in STARTUP_TOPICS:  # the engagement's ring on x, as a graph's run starts
                    values[topic][:, 0] += STARTUP_X_M * np.exp(-t_s / STARTUP_DECAY_S) * np.sin(2 * np.pi * 0.5 * t_s)
            for k in range(first, min(first + 32, n)):
                for topic, (channels, units) in TOPICS.items():
                    size = sizes[topic]
                    if k % size:
                        continue
                    m = min(size, n - k)
                    if (topic, m) not in templates:
                        templates[(topic, m)] = template(channels, units, m)
                    raw, at = templates[(topic, m)]
                    ns = int(k * 1e9 / fs)
                    raw[4:12] = struct.pack("<iI", ns // 1_000_000_000, ns % 1_000_000_000)
                    raw[at:at + 8] = struct.pack("<Q", k)
                    raw[len(raw) - 16 * m:] = values[topic][k - first:k - first + m].tobytes()
                    wr.write(conns[topic], ns, bytes(raw))
                    written += 1
                if k % int(fs) == 0:
                    ns = int(k * 1e9 / fs)
                    st = Status(header=Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                                              frame_id="bench"), index=k, state="active", gain=1.0,
                                nonfinite_inputs=0, missing_inputs=0, safe_entries=0, saturations=0, index_gaps=0,
                                duplicates=0, disordered=0)
                    wr.write(status_conn, ns, store.serialize_cdr(st, "msgs_schema/msg/ControllerStatus"))
                    written += 1
    return written


def time_analyze(bag: Path, out: Path) -> tuple[float, float]:
    """(wall s, peak RSS MiB) of `etiso analyze` run as its own process."""
    exe = Path(sys.executable).with_name("etiso")
    cmd = [str(exe) if exe.exists() else sys.executable, *([] if exe.exists() else ["-m", "offline_opt.cli"]),
           "analyze", str(bag), "--out", str(out)]
    wrapper = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
               "r = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
               "w = time.perf_counter() - t; "
               "m = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024; "
               "print(r.stderr[-2000:], file=sys.stderr) if r.returncode else None; "
               "print(w, m, r.returncode)")
    res = subprocess.run([sys.executable, "-c", wrapper, *cmd], capture_output=True, text=True, check=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    wall, mem, code = res.stdout.split()
    if int(code) != 0:
        raise SystemExit(f"etiso analyze failed on {bag}:\n{res.stderr}")
    return float(wall), float(mem)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--short-fraction", type=float, default=0.1, help="the second bag's length, as a fraction")
    ap.add_argument("--fs", type=float, default=1024.0)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--block", type=int, default=0,
                    help="every topic in blocks of this many samples (default 0: as the graph records)")
    args = ap.parse_args(argv)
    from offline_opt.export.nominal import nominal_filters_document
    from offline_opt.runtime.machine import machine_line

    print(f"analysis benchmark; {machine_line()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="etiso-analysis-bench-") as tmp:
        tmp = Path(tmp)
        filters = tmp / "filters.json"
        filters.write_text(json.dumps(nominal_filters_document("omnisens", args.fs)))
        rows = []
        for seconds in (args.hours * 3600 * args.short_fraction, args.hours * 3600):
            bag = tmp / f"bag_{int(seconds)}s"
            t0 = time.perf_counter()
            count = write_bag(bag, seconds, args.fs, filters, block=args.block)
            t_write = time.perf_counter() - t0
            size = sum(p.stat().st_size for p in bag.iterdir()) / 2**20
            walls, mems = [], []
            for r in range(args.repeats):
                w, m = time_analyze(bag, tmp / f"an_{int(seconds)}_{r}")
                walls.append(w)
                mems.append(m)
            welch = json.loads((tmp / f"an_{int(seconds)}_0" / "asd.json").read_text())["welch"]
            print(f"{seconds:7.0f} s: the first {welch['discarded_s']:.1f} s left out ({welch['discard']})", flush=True)
            rows.append((seconds, count, size, t_write, walls, max(mems)))
            print(f"{seconds:7.0f} s at {args.fs:g} Hz: {count} messages, {size:.0f} MiB (written in {t_write:.1f} s); "
                  f"etiso analyze median {statistics.median(walls):.2f} s over {len(walls)} "
                  f"({', '.join(f'{w:.2f}' for w in walls)}); peak RSS {max(mems):.0f} MiB", flush=True)
        (s0, _c0, _z0, _t0, w0, m0), (s1, _c1, _z1, _t1, w1, m1) = rows
        print(f"ratio long/short: length {s1 / s0:.1f}x, time {statistics.median(w1) / statistics.median(w0):.2f}x, "
              f"peak memory {m1 / m0:.2f}x")
        print(f"target: 1 h in < 10 s: {'met' if args.hours >= 1 and statistics.median(w1) < 10 else 'NOT met'} "
              f"({statistics.median(w1):.1f} s for {s1:.0f} s of record)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
