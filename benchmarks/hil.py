"""Benchmark: a hardware-in-the-loop rig around the controller node alone, beside the machine's floors.

Run:  .venv/bin/python benchmarks/hil.py [--config omnisens] [--duration 10] [--rates 1024] [--pairs 5]
                                        [--rt-priority N] [--instrument-units]

What a HIL bench has: the controller runs in its own process
(``etiso node controller`` with ``external_inputs: true``: volatile
subscriptions, as for a real sensor's driver), and this process stands in for
the hardware.  It is plain rclpy, none of our sensor nodes: a thread paced by
the wall clock publishes sample k of the HoQI and of the inertial sensor(s)
every 1/fs s (seeded noise at the sensors' level), and the executor's thread
timestamps each command that comes back on /controller/command.

Each of ``--pairs`` rounds, per rate, measures three things one after the other (benchmarks/floors.py):
the bare C loop's late wake-ups (the machine's floor for a deadline), the same rig around a bare rclpy
echo node (the controller's topics, types, QoS and executor, answering at once: the floor for a round
trip), and the rig around the controller.  It prints the controller's late commands (a command not back
when the next sample is due, or never back) over the bare loop's late fraction, and its round trip (from
the last sensor message of sample k to its command: p50, p99, max) over the echo's, then the medians over
the rounds.  Goals (issue 25): late / floor <= 2x and round trip p50 < 1 ms in every round; moonshot 1.2x
and 0.5 ms.  ``--rt-priority``: SCHED_FIFO for the controller and for the rig (said once where refused).
``--instrument-units``: the rig speaks as a rig's drivers do, in volts (the configuration with
``chain.response: instrument``; the nominal filters then carry the calibration filters, and the controller
refuses SI blocks); the values are the SI noise times the readouts' volts per metre.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # floors.py


def start_controller(config: str, filters: Path, fs: float, env: dict, log: Path) -> subprocess.Popen:
    params = {"filters": str(filters), "sensors": config, "fs": float(fs), "external_inputs": True,
              "missing_after": 0}
    args = [a for k, v in params.items() for a in ("-p", f"{k}:={json.dumps(v) if isinstance(v, str) else v}")]
    cmd = [sys.executable, "-c", "import sys; from offline_opt.cli import main; sys.exit(main())",
           "node", "controller", "--ros-args", *args]
    return subprocess.Popen(cmd, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT, text=True)


def wait_for(predicate, timeout_s: float, what: str, spin) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f"hil: {what} after {timeout_s:g} s")
        spin(0.05)


def start_echo(config: str, fs: float, env: dict, log: Path) -> subprocess.Popen:
    from floors import echo_command

    return subprocess.Popen(echo_command(config, fs), env=env, stdout=log.open("w"), stderr=subprocess.STDOUT,
                            text=True)


def run_rate(config: str, fs: float, duration: float, filters: Path, env: dict, tmp: Path, rt_priority,
             responder: str = "controller", volts_per_unit: float | None = None) -> dict:
    import rclpy
    from msgs_schema.msg import SampleBlock
    from rclpy.experimental import EventsExecutor

    from et_isolation_nodes import common
    from et_isolation_nodes.common_topics import COMMAND, HOQI, sensor_topics
    from et_isolation_nodes.realtime import wait_until

    log = tmp / f"{responder}_{int(fs)}.log"
    ctrl = (start_controller(config, filters, fs, env, log) if responder == "controller"
            else start_echo(config, fs, env, log))
    rclpy.init()
    node = rclpy.create_node("hil_rig")
    executor = EventsExecutor()
    executor.add_node(node)
    n = int(round(duration * fs))
    sent = np.full(n, np.nan)
    back = np.full(n, np.nan)
    try:
        topics = [HOQI] + sorted(set(sensor_topics(config).values()))
        channels = {t: ("x", "theta") for t in topics}
        if config == "brs_t360":  # the T360 gives x, the BRS theta
            channels = {HOQI: ("x", "theta"), "/sensors/t360": ("x",), "/sensors/brs": ("theta",)}
        pubs = {t: node.create_publisher(SampleBlock, t, common.EXTERNAL_QOS) for t in topics}
        units = (lambda c: "V") if volts_per_unit else (lambda c: "m" if c == "x" else "rad")
        scale = volts_per_unit or 1.0
        msgs = {t: common.make_block(SampleBlock, 0, fs, channels[t], [units(c) for c in channels[t]],
                                     [0.0] * len(channels[t]), "hil_rig") for t in topics}

        def on_command(msg):
            now = time.perf_counter()
            for i in range(msg.first_index, msg.first_index + msg.samples_per_channel):
                if 0 <= i < n and np.isnan(back[i]):
                    back[i] = now

        node.create_subscription(SampleBlock, COMMAND, on_command, common.EXTERNAL_QOS)

        def spin(t):
            executor.spin_once(timeout_sec=t)

        wait_for(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values())
                 and node.count_publishers(COMMAND) >= 1, 60.0, "the controller's topics not matched", spin)
        wait_for(lambda: "active:" in log.read_text(), 60.0, f"the {responder} not active (see {log})", spin)
        rng = np.random.default_rng(0)
        noise = rng.normal(scale=1e-9, size=(n, 2))
        period = 1.0 / fs

        def rig():
            if rt_priority is not None:
                from et_isolation_nodes.realtime import request_scheduling

                request_scheduling(rt_priority)
            t0 = time.perf_counter() + 0.05
            for k in range(n):
                wait_until(t0 + k * period)
                x, th = noise[k]
                for t in topics:
                    values = [scale * (x if c == "x" else th) for c in channels[t]]
                    pubs[t].publish(common.fill_block(msgs[t], k, fs, values, 1))
                sent[k] = time.perf_counter()
            rig.t0 = t0

        thread = threading.Thread(target=rig, daemon=True)
        thread.start()
        while thread.is_alive():
            spin(0.01)
        end = time.monotonic() + 1.0  # the last commands
        while time.monotonic() < end and np.isnan(back[-1]):
            spin(0.01)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
        ctrl.send_signal(2)
        try:
            ctrl.wait(timeout=10)
        except subprocess.TimeoutExpired:
            ctrl.kill()
    t0 = rig.t0
    next_due = t0 + (np.arange(n) + 1) * (1.0 / fs)
    missed = int(np.sum(~(back <= next_due)))  # late, or never back
    rtt = (back - sent)[np.isfinite(back)] * 1e3
    pct = {p: float(np.percentile(rtt, p)) if rtt.size else None for p in (50, 99, 99.9)}
    return {"responder": responder, "fs": fs, "samples": n, "missed": missed, "late_fraction": missed / n, "never_back": int(np.sum(np.isnan(back))),
            "rtt_ms": {"p50": pct[50], "p99": pct[99], "p99.9": pct[99.9], "max": float(rtt.max()) if rtt.size else None}}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="omnisens", choices=("omnisens", "brs_t360"))
    ap.add_argument("--duration", type=float, default=10.0, help="s of wall time per run")
    ap.add_argument("--rates", type=float, nargs="+", default=[1024.0])
    ap.add_argument("--pairs", type=int, default=5, help="rounds of (bare loop, echo, controller) per rate")
    ap.add_argument("--rt-priority", type=int)
    ap.add_argument("--instrument-units", action="store_true",
                    help="volts from the rig and the calibration filters in the controller (chain.response: instrument)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from et_isolation_nodes.common import localhost_env
    from et_isolation_nodes.domain import reserve_domain_id
    from et_isolation_nodes.realtime import PRIORITY_ENV, request_scheduling
    from floors import bare_loop, floor_text, ratio
    from offline_opt.export.nominal import nominal_filters_document
    from offline_opt.runtime.machine import machine_line

    domain = reserve_domain_id()
    os.environ.update(localhost_env(domain))
    env = dict(os.environ)
    if args.rt_priority is not None:
        env[PRIORITY_ENV] = str(args.rt_priority)
    sched = request_scheduling(args.rt_priority)
    tmp = Path(tempfile.mkdtemp(prefix="etiso-hil-"))
    print(f"HIL rig benchmark, {args.config}, {'volts in, calibration filters in the controller, ' if args.instrument_units else ''}nominal filters, controller in its own process; {machine_line()}; "
          f"rig {sched['policy']} (rt-priority {args.rt_priority or 'not asked'})", flush=True)

    def rtt_text(r):
        rtt = r["rtt_ms"]
        return (f"late {r['missed']} of {r['samples']} ({100 * r['late_fraction']:.2f} %, {r['never_back']} never back), "
                f"round trip p50 {rtt['p50']:.3f} ms p99 {rtt['p99']:.3f} ms max {rtt['max']:.1f} ms")

    for fs in sorted(args.rates):
        filters = tmp / f"filters_{int(fs)}.json"
        design_cfg, volts = args.config, None
        if args.instrument_units:
            import dataclasses

            from offline_opt.models.configuration import load_configuration
            from offline_opt.models.instruments import ChainParams

            design_cfg = load_configuration(args.config)
            design_cfg = dataclasses.replace(design_cfg, chain=ChainParams(response="instrument"))
            volts = design_cfg.chain.readout_v_per_m
        filters.write_text(json.dumps(nominal_filters_document(design_cfg, fs)))
        late_ratios, p50s, rtt_ratios = [], [], []
        for round_ in range(1, args.pairs + 1):
            floor = bare_loop(fs, args.duration)
            echo = run_rate(args.config, fs, args.duration, filters, env, tmp, args.rt_priority, "echo", volts)
            ctrl = run_rate(args.config, fs, args.duration, filters, env, tmp, args.rt_priority, "controller", volts)
            late_ratios.append(ratio(ctrl["late_fraction"], floor["late_fraction"]))
            p50s.append(ctrl["rtt_ms"]["p50"])
            rtt_ratios.append(ratio(ctrl["rtt_ms"]["p50"], echo["rtt_ms"]["p50"]))
            print(f"round {round_}, {fs:g} Hz, {args.duration:g} s each:\n  {floor_text(floor)}\n"
                  f"  echo node: {rtt_text(echo)}\n  controller: {rtt_text(ctrl)}\n"
                  f"  controller late / bare loop late {late_ratios[-1]:.2f}x; round trip p50 / echo's "
                  f"{rtt_ratios[-1]:.2f}x", flush=True)
        med = statistics.median
        print(f"HIL {fs:g} Hz, median of {args.pairs}: controller late / bare loop late {med(late_ratios):.2f}x "
              f"(rounds: {', '.join(f'{r:.2f}' for r in late_ratios)}; goal <= 2x in every round: "
              f"{'met' if max(late_ratios) <= 2 else 'missed'}, moonshot 1.2x); round trip p50 {med(p50s):.3f} ms "
              f"(rounds: {', '.join(f'{p:.3f}' for p in p50s)}; goal < 1 ms in every round: "
              f"{'met' if max(p50s) < 1 else 'missed'}, moonshot 0.5 ms); over the echo's {med(rtt_ratios):.2f}x",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
