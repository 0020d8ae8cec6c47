"""The machine's own floors for the realtime benchmarks: what a loop that does nothing achieves, in the same run.

A 2-core VM wakes a bare C loop late 1-4 % of the time, SCHED_FIFO or not, and one run can be 3x worse
than the next.  So a realtime figure means something only beside the floor measured just before it, on the
same machine (issue 25).  Two floors:

* :func:`bare_loop`: a periodic loop at the benchmark's rate that sleeps to absolute deadlines and does no
  work: C (``clock_nanosleep(TIMER_ABSTIME)``, built here at run time with the system's ``cc``), or, with no
  compiler, Python sleeping then spinning as ``realtime.wait_until`` does.  A wake-up later than one period
  after its deadline is a deadline that the graph would have missed with no work at all.
* :class:`EchoNode` (``python benchmarks/floors.py echo --config C --fs F``): a bare rclpy node with the
  controller's topics, message types, QoS and executor (``common.run_node``), which answers each sample on
  /controller/command as soon as all its sensor topics have it, with zeros.  The HIL rig drives it exactly as
  it drives the controller, so the controller's round trip over the echo's is what the controller's own work
  costs.

Run alone, it prints the bare loop's figures::

    .venv/bin/python benchmarks/floors.py loop --fs 1024 --duration 30
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

C_LOOP = r"""
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
/* n periods at fs Hz to absolute deadlines; prints each wake-up's lateness after its deadline, in ns */
int main(int argc, char **argv) {
    double fs = atof(argv[1]);
    long n = atol(argv[2]);
    long period = (long)(1e9 / fs + 0.5);
    long *late = malloc(sizeof(long) * (size_t)n);
    struct timespec due, now;
    clock_gettime(CLOCK_MONOTONIC, &due);
    for (long k = 0; k < n; k++) {
        due.tv_nsec += period;
        while (due.tv_nsec >= 1000000000L) { due.tv_nsec -= 1000000000L; due.tv_sec += 1; }
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &due, NULL);
        clock_gettime(CLOCK_MONOTONIC, &now);
        late[k] = (now.tv_sec - due.tv_sec) * 1000000000L + (now.tv_nsec - due.tv_nsec);
    }
    for (long k = 0; k < n; k++) printf("%ld\n", late[k]);
    return 0;
}
"""

_built: dict[str, Path] = {}


def _c_loop_binary() -> Path | None:
    """The C loop, compiled once per process (None: no C compiler here)."""
    if "loop" in _built:
        return _built["loop"]
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        return None
    tmp = Path(tempfile.mkdtemp(prefix="etiso-floor-"))
    src, exe = tmp / "loop.c", tmp / "loop"
    src.write_text(C_LOOP)
    done = subprocess.run([cc, "-O2", "-o", str(exe), str(src)], capture_output=True, text=True)
    if done.returncode != 0:
        print(f"floors: {cc} could not build the bare loop ({done.stderr.strip()[:200]}); the Python loop instead",
              file=sys.stderr)
        return None
    _built["loop"] = exe
    return exe


def _python_lateness(fs: float, n: int) -> np.ndarray:
    from et_isolation_nodes.realtime import wait_until

    period = 1.0 / fs
    late = np.empty(n)
    t0 = time.perf_counter()
    for k in range(n):
        due = t0 + (k + 1) * period
        late[k] = wait_until(due) - due
    return late


def lateness_summary(late_s: np.ndarray, fs: float, kind: str) -> dict:
    """The late wake-ups (more than one period after the deadline) and the lateness percentiles, in ms."""
    period = 1.0 / fs
    return {"kind": kind, "fs_hz": fs, "periods": int(late_s.size), "late": int(np.sum(late_s > period)),
            "late_fraction": float(np.mean(late_s > period)),
            "p50_ms": float(np.percentile(late_s, 50) * 1e3), "p99_ms": float(np.percentile(late_s, 99) * 1e3),
            "max_ms": float(late_s.max() * 1e3)}


def bare_loop(fs: float, duration_s: float, language: str = "c") -> dict:
    """Run the bare periodic loop for ``duration_s`` at ``fs``: its late wake-ups (see :func:`lateness_summary`).

    ``language="c"`` falls back to Python, said in ``kind``, when no compiler builds it.
    """
    n = int(round(fs * duration_s))
    exe = _c_loop_binary() if language == "c" else None
    if exe is not None:
        out = subprocess.run([str(exe), repr(float(fs)), str(n)], capture_output=True, text=True, check=True).stdout
        return lateness_summary(np.array(out.split(), dtype=float) * 1e-9, fs, "C clock_nanosleep")
    return lateness_summary(_python_lateness(fs, n), fs, "Python sleep+spin")


def floor_text(floor: dict) -> str:
    return (f"bare loop ({floor['kind']}) {floor['fs_hz']:g} Hz: {floor['late']} of {floor['periods']} late "
            f"({100 * floor['late_fraction']:.2f} %), lateness p50 {floor['p50_ms']:.3f} ms p99 {floor['p99_ms']:.3f} ms "
            f"max {floor['max_ms']:.1f} ms")


def ratio(figure: float, floor: float) -> float:
    """figure / floor; a floor of 0 gives inf for a non-zero figure and 1 for a zero one (both clean)."""
    if floor > 0:
        return figure / floor
    return 1.0 if figure == 0 else float("inf")


def echo_node_factory(config: str, fs: float):
    """A node that answers every sample of the controller's inputs at once (the HIL rig's floor)."""
    from msgs_schema.msg import SampleBlock
    from rclpy.node import Node

    from et_isolation_nodes import common

    class EchoNode(Node):
        def __init__(self):
            super().__init__("controller")
            topics = sorted({common.HOQI, *common.sensor_topics(config).values()})
            self.needed = len(topics)
            self.have: dict[int, int] = {}
            self.cmd_pub = common.BlockPublisher(self, SampleBlock, common.COMMAND, fs, ("force_x", "torque_y"),
                                                 ("N", "N m"), "controller")
            for topic in topics:
                common.subscribe(self, SampleBlock, topic, self.on_sensor, common.EXTERNAL_QOS)
            self.get_logger().info(f"active: echo of {', '.join(topics)} at {fs:g} Hz")

        def on_sensor(self, msg):
            for i in range(msg.first_index, msg.first_index + msg.samples_per_channel):
                got = self.have.get(i, 0) + 1
                if got == self.needed:
                    del self.have[i]
                    self.cmd_pub.publish(i, (0.0, 0.0))
                else:
                    self.have[i] = got

    return EchoNode()


def echo_command(config: str, fs: float) -> list[str]:
    """The command line of the echo node's process (for the HIL rig, in place of the controller's)."""
    return [sys.executable, str(Path(__file__).resolve()), "echo", "--config", config, "--fs", repr(float(fs))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    loop = sub.add_parser("loop", help="the bare periodic loop's late wake-ups")
    loop.add_argument("--fs", type=float, default=1024.0)
    loop.add_argument("--duration", type=float, default=30.0)
    loop.add_argument("--language", choices=("c", "python"), default="c")
    echo = sub.add_parser("echo", help="the bare rclpy echo node (what the HIL rig drives as its floor)")
    echo.add_argument("--config", default="omnisens")
    echo.add_argument("--fs", type=float, default=1024.0)
    args = ap.parse_args(argv)
    if args.what == "loop":
        from offline_opt.runtime.machine import machine_line

        print(machine_line())
        print(floor_text(bare_loop(args.fs, args.duration, args.language)))
        return 0
    from et_isolation_nodes import common

    return common.run_node(lambda: echo_node_factory(args.config, args.fs), [])


if __name__ == "__main__":
    sys.exit(main())
