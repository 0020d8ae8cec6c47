"""``etiso sim``: run the graph composed (one process, EventsExecutor) or one process per node.

Examples
--------
Run from a shell (needs the ros extra)::

    etiso sim omnisens --filters out/omnisens/filters.json --duration 10 --bag bags/demo
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from offline_opt.errors import ConfigError

from . import common
from .domain import reserve_domain_id
from .graph import awaited_counts, build_graph, expected_counts


def preflight(config: str, filters: str, bag: str, fs: float, duration: float, force: bool = False) -> None:
    """Everything that can be checked before a node starts: the run does not start on bad input.

    The bag's parent folder is made if missing (nothing else is written before the run).  ``force``: run
    filters designed for another configuration.
    """
    from offline_opt.models.configuration import load_configuration
    from offline_opt.models.run_identity import require_match
    from offline_opt.runtime.filter_file import read_filter_file

    if not (duration > 0 and fs > 0):
        raise ConfigError(f"--duration and --fs must be > 0 (got {duration}, {fs})")
    cfg = load_configuration(config)
    design = read_filter_file(filters, fs)
    require_match(str(filters), design.config, "this run", cfg.name, force)
    require_same_chain(str(filters), design, config, cfg)
    if Path(bag).exists():
        raise FileExistsError(f"{bag}: the bag already exists (choose another name; nothing is overwritten)")
    Path(bag).parent.mkdir(parents=True, exist_ok=True)


def require_same_chain(filters: str, design, config: str, cfg) -> None:
    """The sensors speak the units the filters read: volts with calibration filters (chain.response:
    instrument), SI without.  Not even --force runs them apart: the controller would drop every block."""
    if cfg.chain.active and design.calibration is None:
        raise ConfigError(f"{filters}: no calibration filters, and {config}'s sensors emit volts "
                          f"(chain.response: instrument): export a design for it (etiso optimize {config})")
    if not cfg.chain.active and design.calibration is not None:
        raise ConfigError(f"{filters}: calibration filters for an instrument chain, and {config}'s sensors emit SI "
                          f"(chain.response: ideal): run it with the configuration it was exported for")


def carried_sensors(config: str) -> tuple[str, ...]:
    """The instruments of a configuration's graph: the HoQI and its inertial sensors."""
    from offline_opt.models.configuration import load_configuration

    return {"omnisens": ("hoqi", "omnisens"), "brs_t360": ("hoqi", "t360", "brs")}[load_configuration(config).sensors.kind]


def _check_huddle(config: str, huddle: str, processes: bool) -> None:
    """A huddle of a sensor kind the configuration has, in a composed run (its nodes share one registry name)."""
    from .common_topics import HUDDLE_NODES

    carried = carried_sensors(config)
    if huddle not in HUDDLE_NODES:
        raise ConfigError(f"--huddle: expected one of {', '.join(HUDDLE_NODES)}, got {huddle!r}")
    if huddle not in carried:
        raise ConfigError(f"--huddle {huddle}: the configuration {config} has no {huddle} (its sensors: "
                          f"{', '.join(carried)})")
    if processes:
        raise ConfigError("--huddle: runs composed only (drop --processes)")


def run_sim(config: str, filters: str, duration: float, fs: float, seed: int, bag: str, mode: str = "lockstep",
            processes: bool = False, window: int = 64, domain_id: int | None = None, allow_network: bool = False,
            log=None, ground: str = "model", ground_path: str = "", progress=None, force: bool = False,
            ground_response: str = "", max_lag_s: float = 0.5, intra_process: bool = True,
            await_subscribers=(), rt_priority: int | None = None, cpus: set[int] | None = None,
            excitation=None, loop_closed: bool = True, huddle: str = "") -> dict:
    """Run the graph for ``duration`` s of sim time and record the bag; the runner's report.

    ``progress(commands_in, n_samples)`` is called about 20 times a second.
    ``intra_process`` (composed only): in-process delivery (:mod:`.intra_process`); False sends every
    message through DDS.  ``await_subscribers``: topics on which a subscriber outside the graph must be
    matched before the run starts (it then sees every message).  ``rt_priority``, ``cpus``: SCHED_FIFO
    and CPU affinity for every process of the graph (:mod:`.realtime`; refused: said once, run on).
    ``excitation``: an :class:`~offline_opt.runtime.excitation.ExcitationSpec` added to the actuators (checked
    before anything starts); ``loop_closed`` False: the controller runs, its commands are not applied.
    ``huddle``: three more sensors of this kind side by side on the platform (composed runs only).
    """
    if not max_lag_s > 0:
        raise ConfigError(f"--max-lag: must be > 0 s, got {max_lag_s:g}")
    if excitation is not None:
        excitation.validate(fs, sensors=carried_sensors(config))
    if huddle:
        _check_huddle(config, huddle, processes)
    preflight(config, filters, bag, fs, duration, force)
    if ground != "model" and not Path(ground_path).exists():
        raise ConfigError(f"--ground-path: {ground_path!r} does not exist (ground source {ground})")
    if ground == "miniseed" and not ground_response:
        # without its response the record is in counts: played as metres it would be 1e5 m of ground motion
        raise ConfigError(f"--ground miniseed: {ground_path}: give its instrument response with --ground-response "
                          f"(the record is in counts)")
    if ground_response and not Path(ground_response).is_file():
        raise ConfigError(f"--ground-response: {ground_response!r} does not exist")
    from .common_topics import TOPIC_TYPES

    unknown = [t for t in await_subscribers if t not in TOPIC_TYPES]
    if unknown:
        raise ConfigError(f"--await-subscriber: {', '.join(unknown)} is not a topic of the graph "
                          f"({', '.join(sorted(TOPIC_TYPES))})")
    if rt_priority is not None and not 1 <= rt_priority <= 99:
        raise ConfigError(f"--rt-priority: expected 1 to 99 (SCHED_FIFO's range), got {rt_priority}")
    nodes = build_graph(config, str(Path(filters).resolve()), str(Path(bag).resolve()), fs, seed, mode=mode,
                        ground_source=ground, ground_path=str(Path(ground_path).resolve()) if ground_path else "",
                        ground_response=str(Path(ground_response).resolve()) if ground_response else "",
                        samples=int(round(duration * fs)),
                        excitation=excitation.to_json() if excitation is not None else "", loop_closed=loop_closed,
                        huddle=huddle)
    n = int(round(duration * fs))
    if domain_id is None:  # the caller's ROS_DOMAIN_ID if set (to meet real sensors), else one of our own
        env_id = os.environ.get("ROS_DOMAIN_ID", "")
        domain_id = int(env_id) if env_id.isdigit() else reserve_domain_id()  # held until this process ends
    if not allow_network:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    from .realtime import restore_scheduling

    try:
        if processes:
            from .launcher import run_processes

            report = run_processes(nodes, n, fs, mode, window, log=log, progress=progress, max_lag_s=max_lag_s,
                                   await_subscribers=await_subscribers, rt_priority=rt_priority, cpus=cpus)
        else:
            report = _run_composed(nodes, n, fs, mode, window, progress, max_lag_s, intra_process,
                                   await_subscribers, rt_priority, cpus, log)
    finally:
        restore_scheduling()
    return report


def _run_composed(nodes, n, fs, mode, window, progress=None, max_lag_s: float = 0.5, use_bus: bool = True,
                  await_subscribers=(), rt_priority=None, cpus=None, log=None) -> dict:
    from rclpy.experimental import EventsExecutor

    from . import common_topics as topics
    from .intra_process import Bus, installed
    from .realtime import QuietGC, request_scheduling
    from .registry import node_class
    from .sim_runner import SimRunner

    bus = None
    if use_bus:
        # /sim/step too: in realtime the runner's executor timer grants (sim_runner), so every callback runs
        # in the executor's thread.
        carried = {t for spec in nodes for t in spec.publishes} | {topics.STEP}
        bus = Bus(carried)
    common.init_ros([])
    built = []
    runner = executor = None
    quiet = QuietGC()
    try:
        with installed(bus):
            for spec in nodes:
                built.append(node_class(spec.name)(spec.params))
            expected = awaited_counts(expected_counts(nodes), await_subscribers, bus.topics if bus else frozenset())
            runner = SimRunner(n, fs, expected, mode=mode, window=window, progress=progress, max_lag_s=max_lag_s,
                               collect_garbage=quiet.collect)
        # After the nodes (their DDS threads stay under the default policy: at SCHED_FIFO, Fast DDS threads that
        # wait on each other spun at 95 % of both cores here and starved the graph), before the executor, whose
        # timers thread inherits it with this one.
        scheduling = request_scheduling(rt_priority, cpus, say=log)
        executor = EventsExecutor()
        for node in built + [runner]:
            executor.add_node(node)
        t0 = time.perf_counter()
        with quiet:
            common.spin_until(executor, runner.done)
        report = runner.report()
        report["total_wall_s"] = time.perf_counter() - t0
        report["status"] = _controller_status(built)
        converters = _converter_clips(built)
        if converters is not None:
            report["converters"] = converters
        report["processes"] = False
        report["intra_process"] = {"messages": bus.delivered} if bus is not None else None
        report["gc"] = quiet.report()
        report["scheduling"] = scheduling
        stopped_by = common.interrupted()
        if stopped_by:
            report["error"] = f"interrupted ({stopped_by}): the graph was stopped and the bag closed"
            report["exit_code"] = 130 if stopped_by == "SIGINT" else 143
        elif runner.exit_code:
            report["exit_code"] = runner.exit_code
        return report
    finally:
        common.close_and_shutdown(list(reversed(built)) + ([runner] if runner is not None else []), executor)


def _converter_clips(built) -> dict | None:
    """With an instrument chain: the readings each ADC clipped at its range and the commands each DAC clipped,
    by node (None without a chain).  Counted in the nodes; a composed run reads them here."""
    out = {}
    for node in built:
        chain = getattr(node, "chain", None)
        if chain is not None:
            out[f"{node.get_name()} adc"] = chain.clipped
        dacs = getattr(node, "dacs", None)
        if dacs is not None:
            out["plant_sim dac"] = sum(d.clipped for d in dacs)
    return out or None


def _controller_status(built) -> dict:
    for node in built:
        if node.get_name() == "controller" and node.core is not None:
            s = node.status()
            return {k: getattr(s, k) for k in ("state", "gain", "nonfinite_inputs", "missing_inputs", "safe_entries",
                                               "saturations", "index_gaps", "duplicates", "disordered")}
    return {}
