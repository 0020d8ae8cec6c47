"""ground_playback: ground x and theta, one sample per granted index, on /ground/motion.

Parameters: ``config`` (omnisens, brs_t360 or a YAML path), ``fs`` (Hz), ``seed``,
``source`` (``model``: seeded series with the configuration's ground ASDs;
``miniseed``: ``path`` (+ ``response``, StationXML) read with obspy, x from it
and theta from the model; ``bag``: /ground/motion of the bag at ``path``).
It publishes sample k once /sim/step has granted index k, every sample granted
at once in one block.
"""
from __future__ import annotations

from rclpy.node import Node

from . import common


class GroundPlayback(Node):
    MAX_BLOCK = 256  #: samples per message at most (4 KB)
    DEFAULTS = {"config": "omnisens", "fs": 1024.0, "seed": 0, "source": "model", "path": "", "response": ""}

    def __init__(self, params: dict | None = None):
        super().__init__("ground_playback", parameter_overrides=common.overrides(params))
        from msgs_schema.msg import SampleBlock, Step

        from offline_opt.models.configuration import load_configuration

        self.Block = SampleBlock
        p = common.declare(self, self.DEFAULTS)
        self.fs = float(p["fs"])
        cfg = load_configuration(p["config"])
        self.source = ground_source(cfg, self.fs, int(p["seed"]), p["source"], p["path"], p["response"])
        self.next_index = 0
        self.pub = common.BlockPublisher(self, SampleBlock, common.GROUND, self.fs, ("x", "theta"), ("m", "rad"),
                                         "ground_playback")
        common.subscribe(self, Step, common.STEP, self.on_step)

    def on_step(self, msg) -> None:
        # Everything granted goes out as one block (ground is exogenous: it may run ahead of the loop).
        while self.next_index <= msg.index:
            n = min(msg.index + 1 - self.next_index, self.MAX_BLOCK)
            values = []
            for _ in range(n):
                values.extend(self.source.next())
            self.pub.publish(self.next_index, values, n)
            self.next_index += n


def ground_source(cfg, fs: float, seed: int, source: str = "model", path: str = "", response: str = "",
                  taps: int = 2**18):
    """The ground series to play: the configuration's model (seeded), a MiniSEED record (x; theta from the
    model) or the /ground/motion of a recorded bag."""
    from pathlib import Path

    from offline_opt.errors import ConfigError
    from offline_opt.models.emulation import model_ground
    from offline_opt.runtime.ground_sources import ArrayGround

    if source == "model":
        return model_ground(cfg, fs, seed, taps)
    if not path:
        raise ConfigError(f"source {source!r}: the parameter 'path' is empty")
    if not Path(path).exists():
        raise ConfigError(f"{path}: no such file (ground source {source!r})")
    if source == "miniseed":
        from offline_opt.models.ground_records import miniseed_displacement

        return ArrayGround(miniseed_displacement(path, response, fs), theta_source=model_ground(cfg, fs, seed, taps).gt)
    if source == "bag":
        from offline_opt.analysis.bag_io import read_channels

        ch = read_channels(path, common.GROUND)
        return ArrayGround(ch["x"], ch["theta"])
    raise ConfigError(f"source: expected model, miniseed or bag, got {source!r}")


def main(args=None) -> int:
    return common.run_node(GroundPlayback, args)
