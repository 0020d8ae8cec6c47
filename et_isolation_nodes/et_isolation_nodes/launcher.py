"""The project's own launcher: one process per node, for ``etiso sim --processes``.

There is no ``launch`` package here, so this does what we need of it:

* every child gets the run's ROS_DOMAIN_ID and localhost-only discovery
  (set by the caller in this process's environment) and its parameters as a
  ``--params-file``;
* each line a child prints is echoed prefixed with ``[node]``;
* the runner (in this process) starts stepping only once every topic has
  its publishers and subscribers matched;
* on SIGINT (or the end of the run) every child gets SIGINT, then SIGTERM
  and SIGKILL if it does not stop; the recorder closes its bag on SIGINT;
* if a child exits early, the rest are stopped and the run exits with that
  child's code, naming it.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml


def _pump(name: str, stream, sink) -> None:
    for line in iter(stream.readline, ""):
        sink(f"[{name}] {line.rstrip()}")
    stream.close()


class Launcher:
    def __init__(self, nodes, log=None, env: dict | None = None):
        self.nodes = nodes
        self.env = env or {}  #: node name -> variables added to that child's environment
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.children: dict[str, subprocess.Popen] = {}
        self.threads: list[threading.Thread] = []
        self._tmp = tempfile.TemporaryDirectory(prefix="etiso-launch-")

    def start(self) -> None:
        for spec in self.nodes:
            params = Path(self._tmp.name) / f"{spec.name}.yaml"
            params.write_text(yaml.safe_dump({spec.name: {"ros__parameters": spec.params}}))
            cmd = [sys.executable, "-c", "import sys; from offline_opt.cli import main; sys.exit(main())",
                   "node", spec.name, "--ros-args", "--params-file", str(params)]
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
                                    env={**os.environ, **self.env.get(spec.name, {})})
            self.children[spec.name] = proc
            t = threading.Thread(target=_pump, args=(spec.name, proc.stdout, self.log), daemon=True)
            t.start()
            self.threads.append(t)

    def failed(self) -> tuple[str, int] | None:
        """The first child that has exited (any exit before the end is a failure)."""
        for name, proc in self.children.items():
            code = proc.poll()
            if code is not None:
                return name, code
        return None

    def stop(self, timeout_s: float = 10.0) -> dict[str, int]:
        for proc in self.children.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout_s
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for proc in self.children.values():
                try:
                    proc.wait(timeout=max(deadline - time.monotonic(), 0.1))
                except subprocess.TimeoutExpired:
                    proc.send_signal(sig)
            deadline = time.monotonic() + 3.0
        for proc in self.children.values():
            proc.wait()
        for t in self.threads:
            t.join(timeout=1.0)
        self._tmp.cleanup()
        return {name: proc.returncode for name, proc in self.children.items()}


def run_processes(nodes, n: int, fs: float, mode: str, window: int, log=None, progress=None,
                  max_lag_s: float = 0.5, await_subscribers=(), rt_priority: int | None = None,
                  cpus: set[int] | None = None) -> dict:
    from rclpy.experimental import EventsExecutor

    from . import common
    from .graph import awaited_counts, expected_counts
    from .realtime import CPUS_ENV, PRIORITY_ENV, QuietGC, request_scheduling
    from .sim_runner import SimRunner

    # The controller's process alone asks for the scheduling (common.run_node): every node at SCHED_FIFO on two
    # cores livelocked (two processes spinning at 95 % before the run had started).
    env = {}
    if rt_priority is not None:
        env[PRIORITY_ENV] = str(rt_priority)
    if cpus:
        env[CPUS_ENV] = ",".join(map(str, sorted(cpus)))
    launcher = Launcher(nodes, log, {"controller": env})
    quiet = QuietGC()
    common.init_ros([])
    runner = executor = None
    failed = scheduling = None
    t0 = time.perf_counter()
    try:
        launcher.start()
        runner = SimRunner(n, fs, awaited_counts(expected_counts(nodes), await_subscribers), mode=mode,
                           window=window, progress=progress, max_lag_s=max_lag_s, collect_garbage=quiet.collect)
        scheduling = request_scheduling(rt_priority, cpus, say=log)  # the runner's process: its clock thread
        executor = EventsExecutor()
        executor.add_node(runner)

        def watch_children():
            nonlocal failed
            failed = failed or launcher.failed()
            if failed is not None and not runner.finished:
                runner.fail(f"node {failed[0]} exited with code {failed[1]}")

        runner.create_timer(0.05, watch_children)
        with quiet:
            common.spin_until(executor, runner.done)
    finally:
        interrupted = common.interrupted()
        report = runner.report() if runner is not None else {"samples": n, "fs_hz": fs, "mode": mode}
        common.close_and_shutdown([runner] if runner is not None else [], executor)
        codes = launcher.stop()
    report.update(processes=True, total_wall_s=time.perf_counter() - t0, exit_codes=codes, status={},
                  gc=quiet.report(), scheduling=scheduling)
    if failed is not None:
        name, code = failed
        report["error"] = f"node {name} exited with code {code} before the run ended; the others were stopped"
        report["exit_code"] = code if code != 0 else 1
    elif interrupted:
        report["error"] = f"interrupted ({interrupted}): every node was stopped and the bag closed"
        report["exit_code"] = 130 if interrupted == "SIGINT" else 143
    elif runner is not None and runner.exit_code:
        report["exit_code"] = runner.exit_code
    else:
        bad = {k: v for k, v in codes.items() if v not in (0, -signal.SIGINT)}
        if bad:
            report["error"] = f"node(s) exited badly at shutdown: {bad}"
            report["exit_code"] = next(iter(bad.values())) or 1
    return report
