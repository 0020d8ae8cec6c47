"""Every runnable node: name -> module (each module has ``main(args=None)``), and ``etiso node NAME``."""
import sys

NODES = {
    "ground_playback": "et_isolation_nodes.ground_playback",
    "plant_sim": "et_isolation_nodes.plant_sim",
    "hoqi_sensor": "et_isolation_nodes.hoqi_sensor",
    "omnisens_sensor": "et_isolation_nodes.omnisens_sensor",
    "t360_sensor": "et_isolation_nodes.t360_sensor",
    "brs_sensor": "et_isolation_nodes.brs_sensor",
    "controller": "et_isolation_nodes.controller",
    "recorder": "et_isolation_nodes.recorder",
    "bag_replay": "et_isolation_nodes.bag_replay",
}
CLASSES = {
    "ground_playback": "GroundPlayback", "plant_sim": "PlantSim", "hoqi_sensor": "HoqiSensor",
    "omnisens_sensor": "OmnisensSensor", "t360_sensor": "T360Sensor", "brs_sensor": "BrsSensor",
    "controller": "Controller", "recorder": "Recorder", "bag_replay": "BagReplay",
}


def node_class(name: str):
    import importlib

    return getattr(importlib.import_module(NODES[name]), CLASSES[name])


def node_main(name: str):
    import importlib

    return importlib.import_module(NODES[name]).main


_UNIT_OF_SUFFIX = {"_s": "s", "_n": "N", "_nm": "N m", "_hz": "Hz"}


def parameter_help(name: str) -> str:
    """The node's parameters, each with its type, default and unit (SI), for ``etiso node NAME --help``."""
    import importlib

    cls, doc = node_class(name), (importlib.import_module(NODES[name]).__doc__ or "").strip()
    lines = [f"usage: etiso node {name} [--ros-args (-p name:=value | --params-file FILE) ...]", "",
             doc.split("\n\n")[0], "", "parameters (type, default, unit):"]
    for key, default in cls.DEFAULTS.items():
        unit = "Hz" if key == "fs" else next((u for sfx, u in _UNIT_OF_SUFFIX.items() if key.endswith(sfx)), "")
        lines.append(f"  {key:<16} {type(default).__name__:<6} default {default!r}" + (f", {unit}" if unit else ""))
    return "\n".join(lines)


def node_entry(argv: list[str]) -> int:
    """``etiso node NAME [--ros-args ...]``; ``etiso node NAME --help`` lists the parameters, starts nothing."""
    if not argv or argv[0] not in NODES:
        print(f"etiso node: expected one of {', '.join(NODES)}", file=sys.stderr)
        return 2
    ros_args_at = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    if {"-h", "--help"} & set(argv[1:ros_args_at]):
        print(parameter_help(argv[0]))
        return 0
    return node_main(argv[0])(args=[sys.argv[0]] + argv[1:])
