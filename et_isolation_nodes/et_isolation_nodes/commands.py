"""The node graph's sub-commands of ``etiso``: ``sim``, ``replay`` and ``node``.

Registered through the entry-point group ``etiso.commands`` (``pyproject.toml``), so the console command
offers them while ``offline_opt`` never imports this package.  Nothing here imports rclpy until a
command runs: ``etiso --help`` works without ROS.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from offline_opt.errors import ConfigError


def register(sub) -> None:
    """Add the graph's sub-commands to the ``etiso`` parser's sub-parsers."""
    r = sub.add_parser(
        "sim", help="run the ROS 2 node graph with the exported filters and record a bag",
        epilog="The instrument chain: a configuration with chain.response: instrument (the shipped omnisens_chain "
               "and brs_t360_chain) runs each sensor through its instrument's response (the T360 a velocity "
               "seismometer with its 360 s corner, the OmniSens mass and the BRS beam read against the platform, "
               "the interferometric readouts' bandwidth) and an ADC (AA filter, range, 24-bit rounding), so the "
               "sensor topics carry volts; the controller undoes the responses with the calibration filters of "
               "filters.json; the commands leave through a DAC (range, 20-bit rounding, AI filter).  Every number "
               "is in the configuration's chain: section (offline_opt/models/instruments.py); chain.adc.enabled "
               "and chain.dac.enabled switch the converters off.  response: ideal (the default) is the graph "
               "without any of it.  A design runs behind the chain it was exported for: etiso optimize "
               "<config> writes the calibration filters when the configuration has the chain.")
    r.add_argument("config", help="omnisens, brs_t360, omnisens_chain, brs_t360_chain (behind the instrument "
                                  "chain) or a YAML path")
    r.add_argument("--filters", required=True, help="filters.json from etiso optimize")
    r.add_argument("--duration", type=float, required=True, help="sim time, s")
    r.add_argument("--fs", type=float, default=1024.0, help="node rate, Hz (the rate filters.json was exported for)")
    r.add_argument("--seed", type=int, default=0, help="seed of the ground and sensor noise: same seed, same bag")
    r.add_argument("--bag", required=True, help="bag folder to create (must not exist)")
    r.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: every sample granted and acknowledged (reproducible); realtime: wall-clock timers")
    r.add_argument("--processes", action="store_true", help="one process per node (default: composed)")
    r.add_argument("--window", type=int, default=64,
                   help="lockstep: samples granted ahead of the last command (1: one at a time; same results)")
    r.add_argument("--ground", choices=("model", "miniseed", "bag"), default="model",
                   help="ground source: the configuration's model (seeded), a MiniSEED file or a recorded bag")
    r.add_argument("--ground-path", default="", help="the MiniSEED file or bag for --ground")
    r.add_argument("--max-lag", type=float, default=0.5, metavar="S",
                   help="realtime: stop and fail once the last command is more than S seconds behind the clock "
                        "(the graph cannot keep up)")
    r.add_argument("--ground-response", default="",
                   help="--ground miniseed: the instrument response (StationXML, dataless SEED or RESP) that "
                        "takes the record from counts to metres (required)")
    r.add_argument("--no-intra-process", action="store_true",
                   help="composed: send every message through DDS (default: in-process delivery, DDS only for "
                        "subscribers outside the process; the same bag)")
    r.add_argument("--await-subscriber", action="append", default=[], metavar="TOPIC",
                   help="start only once a subscriber outside the graph is matched on TOPIC (repeatable): it then "
                        "sees every message")
    r.add_argument("--rt-priority", type=int, metavar="N",
                   help="SCHED_FIFO at priority N (1-99) for the composed process's executor, or with --processes "
                        "for the controller's and the runner's processes; refused: said once, run on")
    r.add_argument("--cpus", default="", metavar="LIST",
                   help="CPU affinity for what --rt-priority applies to, e.g. 1 or 0-1")
    r.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else a random one)")
    r.add_argument("--allow-network", action="store_true",
                   help="let DDS discovery leave this machine (default: localhost only)")
    r.add_argument("--json", action="store_true", help="print the run's summary as one JSON object")
    r.add_argument("--progress", action="store_true", help="a progress bar on stderr, in sim-seconds")
    r.add_argument("--force", action="store_true", help="run filters designed for another configuration")
    r.add_argument("--progress-position", type=int, default=0, help=argparse.SUPPRESS)
    r.add_argument("--excite", action="append", default=[], metavar="CHANNEL",
                   help="add a seeded excitation to this channel, recorded on /excitation, for etiso identify: an "
                        "actuator (force_x, N; torque_y, N m) or a sensor's output, before the controller reads it "
                        "(hoqi_x, hoqi_theta, omnisens_x, omnisens_theta, t360_x, brs_theta: m or rad; one the "
                        "configuration has); repeatable, each channel its own uncorrelated stream")
    r.add_argument("--excite-kind", choices=("white", "sweep"), default="white",
                   help="white: Gaussian, flat over the band; sweep: a logarithmic chirp over the band, repeated")
    r.add_argument("--excite-amplitude", type=float, nargs="+", default=None, metavar="RMS",
                   help="RMS of each excited channel over its band, in its SI unit: one for all, or one for each "
                        "--excite in their order (default 10 for the actuators, N or N m; a sensor channel needs "
                        "it given, in m or rad, e.g. 1.0e-9)")
    r.add_argument("--excite-band", type=float, nargs=2, default=(0.05, 200.0), metavar=("F_LO", "F_HI"),
                   help="the excitation's band, Hz")
    r.add_argument("--excite-period", type=float, default=32.0, metavar="S",
                   help="sweep: the length of one chirp from F_LO to F_HI, s")
    r.add_argument("--open-loop", action="store_true",
                   help="the controller runs but its commands are not applied: the platform moves with the "
                        "ground and the excitation alone")
    r.add_argument("--huddle", choices=("hoqi", "omnisens", "t360", "brs"), metavar="KIND",
                   help="three more KIND sensors (hoqi, omnisens, t360 or brs: one the configuration has) side by "
                        "side on the platform, each with its own seeded noise, recorded on /huddle/KIND_0..2 for "
                        "etiso huddle (composed runs only)")
    r.set_defaults(func=_cmd_sim)

    p = sub.add_parser("replay", help="feed a bag's sensor topics to a fresh controller; compare its commands")
    p.add_argument("bag", help="a bag that etiso sim recorded")
    p.add_argument("--filters", required=True, help="filters.json for the fresh controller")
    p.add_argument("--sensors", choices=("omnisens", "brs_t360"), help="default: from the bag's metadata")
    p.add_argument("--fs", type=float, help="default: from the bag's metadata")
    p.add_argument("--force", action="store_true",
                   help="replay filters designed for another configuration, or sensors other than the run's")
    p.set_defaults(func=_cmd_replay)

    from .registry import NODES  # names only: the registry imports no rclpy

    n = sub.add_parser("node", help="run one node of the graph: etiso node NAME [--ros-args ...]",
                       epilog="everything after NAME goes to the node untouched (--ros-args -p k:=v, "
                              "--params-file F)")
    n.add_argument("name", choices=sorted(NODES), metavar="NAME", help=", ".join(sorted(NODES)))
    n.add_argument("ros_args", nargs=argparse.REMAINDER, help="the node's own arguments: --ros-args -p name:=value ...")
    n.set_defaults(func=_cmd_node)


def _cmd_sim(args) -> int:
    try:
        from et_isolation_nodes.sim import run_sim
    except ImportError as exc:
        raise ConfigError(f"the ROS 2 stack is not installed ({exc}); run make setup") from None
    bar, progress = None, None
    if args.progress:
        from tqdm import tqdm

        bar = tqdm(total=round(args.duration, 3), desc=f"sim {args.config}", unit="sim-s", file=sys.stderr,
                   position=args.progress_position, bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim-s [{elapsed}<{remaining}]")

        shown = [0.0]

        def progress(done, n):  # the runner calls this 20 times a second; a log needs far fewer lines
            now = time.monotonic()
            if now - shown[0] >= (0.5 if sys.stderr.isatty() else 15.0) or done >= n:
                shown[0] = now
                bar.n = done / args.fs
                bar.refresh()
    try:
        report = run_sim(args.config, args.filters, args.duration, args.fs, args.seed, args.bag, mode=args.mode,
                         processes=args.processes, window=args.window, allow_network=args.allow_network,
                         ground=args.ground, ground_path=args.ground_path, ground_response=args.ground_response,
                         max_lag_s=args.max_lag, intra_process=not args.no_intra_process,
                         await_subscribers=tuple(args.await_subscriber), rt_priority=args.rt_priority,
                         cpus=_cpus(args.cpus),
                         domain_id=args.domain_id,
                         progress=progress, force=args.force, excitation=_excitation(args),
                         loop_closed=not args.open_loop, huddle=args.huddle or "")
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(f"etiso sim: {report['commands']}/{report['samples']} samples at {report['fs_hz']:g} Hz "
              f"({report['mode']}, {'processes' if report['processes'] else 'composed'}): "
              f"{report['sim_s']:.1f} sim-s in {report['wall_s']:.2f} wall-s = {report['speed_sim_per_wall']:.2f}x real time")
        if report["mode"] == "realtime":
            lat = report["latency_ms"]
            if lat["median"] is not None:
                print(f"  missed deadlines {report['missed_deadlines']}; cycle latency median {lat['median']:.3f} ms, "
                      f"p99 {lat['p99']:.3f} ms, p99.9 {lat['p99.9']:.3f} ms, max {lat['max']:.3f} ms")
            sched = report.get("scheduling") or {}
            print(f"  scheduling: {sched.get('policy')} priority {sched.get('priority')}, CPUs {sched.get('cpus')}"
                  + (f" (asked for more, refused: {sched['refused']})" if sched.get("refused") else ""))
        status = report["status"]
        print("  controller: " + (", ".join(f"{k} {v}" for k, v in status.items()) if isinstance(status, dict)
                                  else str(status)))
        if report.get("converters"):
            print("  clipped at the converters' range: " + ", ".join(f"{k} {v}" for k, v in report["converters"].items()))
        print(f"  bag: {args.bag}")
    if report.get("error"):
        print(f"etiso sim: error: {report['error']}", file=sys.stderr)
    return int(report.get("exit_code", 0))


def _excitation(args):
    """The run's ExcitationSpec from the --excite options (None without --excite)."""
    if not args.excite:
        return None
    from offline_opt.runtime.excitation import SENSOR_CHANNELS, ExcitationSpec

    amplitude = args.excite_amplitude
    if amplitude is None:  # an unknown channel is refused by name when the spec is checked
        sensors = [c for c in args.excite if c in SENSOR_CHANNELS]
        if sensors:  # 10 N is a sensible push; 10 m on a sensor's output is not
            raise ConfigError(f"--excite {', '.join(sensors)}: give --excite-amplitude, the RMS in the sensor's "
                              f"unit (m or rad; e.g. 1.0e-9)")
        amplitude = [10.0]
    amplitude = amplitude[0] if len(amplitude) == 1 else tuple(amplitude)
    return ExcitationSpec(channels=tuple(args.excite), kind=args.excite_kind, amplitude=amplitude,
                          band_hz=tuple(args.excite_band), period_s=args.excite_period)


def _cpus(text: str):
    if not text:
        return None
    from .realtime import parse_cpus

    try:
        return parse_cpus(text)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _cmd_replay(args) -> int:
    import numpy as np

    try:
        from et_isolation_nodes.replay import replay_into_controller
    except ImportError as exc:
        raise ConfigError(f"the ROS 2 stack is not installed ({exc}); run make setup") from None
    from offline_opt.analysis.analyze import run_metadata
    from offline_opt.analysis.bag_io import bag_info, read_channels
    from offline_opt.models.run_identity import configuration_name, require_match
    from offline_opt.runtime.filter_file import read_filter_file

    from .common_topics import COMMAND, HOQI, sensor_topics

    run = json.loads(run_metadata(args.bag).get("et_isolation.run", "{}") or "{}")
    sensors = args.sensors or run.get("sensors")
    fs = args.fs or run.get("fs_hz")
    if not sensors or not fs:
        raise ConfigError(f"{args.bag}: no run information in metadata.yaml; pass --sensors and --fs")
    design = read_filter_file(args.filters, float(fs))
    if run.get("config"):
        require_match(str(args.filters), design.config, f"the bag {args.bag}'s run", configuration_name(run["config"]),
                      args.force)
        from offline_opt.models.configuration import load_configuration

        from .sim import require_same_chain

        # the bag's sensors speak their run's chain (volts behind instruments, SI without): the filters must read it
        require_same_chain(str(args.filters), design, run["config"], load_configuration(run["config"]))
    require_match("--sensors", sensors, f"the bag {args.bag}'s run", run.get("sensors", ""), args.force)
    present = set(bag_info(args.bag)["topics"])
    missing = sorted({HOQI, COMMAND, *sensor_topics(sensors).values()} - present)
    if missing:  # the controller would wait for them for ever
        raise ConfigError(f"{args.bag}: no {', '.join(missing)} in the bag, which --sensors {sensors} needs "
                          f"(the bag has {', '.join(sorted(present))})")
    recorded = read_channels(args.bag, "/controller/command")
    got = replay_into_controller(args.bag, args.filters, sensors, float(fs))
    ref = np.column_stack([recorded["force_x"], recorded["torque_y"]])
    n = min(len(got), len(ref))
    same = n == len(ref) and np.array_equal(got[:n], ref[:n])
    if same:
        verdict = "identical (float64)"
    else:  # per channel: a force and a torque are not one quantity
        verdict = "max difference " + ", ".join(
            f"{name} {float(np.max(np.abs(got[:n, k] - ref[:n, k]))):.3g} {unit}" if n else f"{name} -"
            for k, (name, unit) in enumerate((("force_x", "N"), ("torque_y", "N m"))))
    print(f"etiso replay: {len(got)} commands from the bag's sensors, {len(ref)} recorded; {verdict}")
    return 0 if same else 1


def _cmd_node(args) -> int:
    """``etiso node NAME [--ros-args ...]``: the arguments are handed to the node untouched."""
    from .registry import node_entry

    return node_entry([args.name, *args.ros_args])
