"""The node graph of a run: which nodes, their parameters, and who publishes and subscribes what.

Pure description (no rclpy), shared by the composed runner and the process
launcher.

Examples
--------
>>> [n.name for n in build_graph("brs_t360", "f.json", "bags/x", fs=1024.0, seed=0)]
['ground_playback', 'plant_sim', 'hoqi_sensor', 't360_sensor', 'brs_sensor', 'controller', 'recorder']
"""
from __future__ import annotations

import dataclasses

from . import common_topics as t


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    name: str  #: node name and module name (et_isolation_nodes.<name>)
    params: dict
    publishes: tuple[str, ...]
    subscribes: tuple[str, ...]


def build_graph(config: str, filters: str, bag: str, fs: float, seed: int, ground_source: str = "model",
                ground_path: str = "", kind: str | None = None, mode: str = "lockstep",
                ground_response: str = "", samples: int = 0, excitation: str = "",
                loop_closed: bool = True, huddle: str = "") -> list[NodeSpec]:
    """The nodes of a run.  ``excitation``: an ExcitationSpec's JSON (offline_opt.runtime.excitation), added by
    the plant to its actuators and by the sensors to their outputs, and recorded on /excitation;
    ``loop_closed`` False: the commands are not applied;
    ``huddle``: a sensor kind (common_topics.HUDDLE_NODES) of which three more sit on the platform, recorded."""
    if kind is None:
        from offline_opt.models.configuration import load_configuration

        kind = load_configuration(config).sensors.kind
    sensors = t.sensor_topics(kind)
    inertial = [("omnisens_sensor", t.OMNISENS)] if kind == "omnisens" else [("t360_sensor", t.T360),
                                                                               ("brs_sensor", t.BRS)]
    base = {"config": config, "fs": float(fs)}
    excited = {"excitation": excitation} if excitation else {}  # the sensors add their channels' values
    nodes = [
        NodeSpec("ground_playback", {**base, "seed": int(seed), "source": ground_source, "path": ground_path,
                                     "response": ground_response},
                 (t.GROUND,), (t.STEP,)),
        NodeSpec("plant_sim", {**base, "seed": int(seed), "excitation": excitation, "loop_closed": bool(loop_closed)},
                 (t.PLATFORM,) + ((t.EXCITATION,) if excitation else ()), (t.GROUND, t.COMMAND)),
        NodeSpec("hoqi_sensor", {**base, "seed": int(seed), **excited}, (t.HOQI,), (t.PLATFORM, t.GROUND)),
    ]
    nodes += [NodeSpec(name, {**base, "seed": int(seed), **excited}, (topic,), (t.PLATFORM,)) for name, topic in inertial]
    huddle_topics = ()
    if huddle:
        node = t.HUDDLE_NODES[huddle]
        huddle_topics = tuple(t.huddle_topic(huddle, i) for i in range(t.HUDDLE_SIZE))
        inputs = (t.PLATFORM, t.GROUND) if huddle == "hoqi" else (t.PLATFORM,)
        nodes += [NodeSpec(node, {**base, "seed": int(seed), "huddle_index": i}, (topic,), inputs)
                  for i, topic in enumerate(huddle_topics)]
    sensor_set = tuple(dict.fromkeys((t.HOQI, sensors["x"], sensors["theta"])))
    nodes.append(NodeSpec("controller", {"filters": filters, "sensors": kind, "fs": float(fs),
                                         "missing_after": 2 if mode == "realtime" else 0},
                          (t.COMMAND, t.STATUS), sensor_set + (t.STEP,)))
    recorded = ((t.GROUND, t.PLATFORM) + sensor_set + (t.COMMAND, t.STATUS) + ((t.EXCITATION,) if excitation else ())
                + huddle_topics)
    import json

    info = {"config": config, "filters": filters, "fs_hz": float(fs), "seed": int(seed), "mode": mode,
            "sensors": kind, "ground_source": ground_source}
    if excitation or not loop_closed:  # only then, so that the bags of the other runs keep their bytes
        info.update(excitation=json.loads(excitation) if excitation else None, loop_closed=bool(loop_closed))
    if huddle:
        info["huddle"] = huddle
    run_info = json.dumps(info)
    nodes.append(NodeSpec("recorder", {"bag": bag, "topics": list(recorded), "run_info": run_info,
                                       "samples": int(samples)}, (t.RECORDED,),
                          recorded))
    return nodes


def expected_counts(nodes: list[NodeSpec]) -> dict[str, tuple[int, int]]:
    """topic -> (publishers, subscribers) of the graph, the runner's own included (it publishes /sim/step)."""
    counts: dict[str, list[int]] = {}
    for n in nodes:
        for topic in n.publishes:
            counts.setdefault(topic, [0, 0])[0] += 1
        for topic in n.subscribes:
            counts.setdefault(topic, [0, 0])[1] += 1
    counts.setdefault(t.STEP, [0, 0])[0] += 1
    counts.setdefault(t.COMMAND, [0, 0])[1] += 1
    counts.setdefault(t.RECORDED, [0, 0])[1] += 1
    return {k: (v[0], v[1]) for k, v in counts.items()}


def awaited_counts(expected: dict, await_subscribers, carried=frozenset()) -> dict:
    """The runner's expected (publishers, subscribers) per topic, with one outside subscriber more on each awaited one.

    A topic that the in-process bus carries has no DDS subscriber in the graph: only the outside one counts.
    """
    out = {t: c for t, c in expected.items() if t not in carried}
    for topic in await_subscribers:
        pubs, subs = expected.get(topic, (0, 0))
        out[topic] = (pubs, 1 if topic in carried else subs + 1)
    return out
