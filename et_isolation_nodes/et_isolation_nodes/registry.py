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


def node_entry(argv: list[str]) -> int:
    """``etiso node NAME [--ros-args ...]``."""
    if not argv or argv[0] not in NODES:
        print(f"etiso node: expected one of {', '.join(NODES)}", file=sys.stderr)
        return 2
    return node_main(argv[0])(args=[sys.argv[0]] + argv[1:])
