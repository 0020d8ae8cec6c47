"""ground_playback: ground x and theta, one sample per granted index, on /ground/motion.

Parameters: ``config`` (omnisens, brs_t360 or a YAML path), ``fs`` (Hz), ``seed``,
``source`` (``model``: seeded series with the configuration's ground ASDs;
``miniseed``: ``path`` (+ ``response``, StationXML) read with obspy, x from it
and theta from the model; ``bag``: /ground/motion of the bag at ``path``).
It publishes sample k once /sim/step has granted index k.
"""
from __future__ import annotations

from rclpy.node import Node

from . import common


class GroundPlayback(Node):
    DEFAULTS = {"config": "omnisens", "fs": 1024.0, "seed": 0, "source": "model", "path": "", "response": ""}

    def __init__(self, params: dict | None = None):
        super().__init__("ground_playback", parameter_overrides=common.overrides(params))
        from msgs_schema.msg import SampleBlock, Step

        from offline_opt.configuration import load_configuration
        from offline_opt.ground_series import ground_source

        self.Block = SampleBlock
        p = common.declare(self, self.DEFAULTS)
        self.fs = float(p["fs"])
        cfg = load_configuration(p["config"])
        self.source = ground_source(cfg, self.fs, int(p["seed"]), p["source"], p["path"], p["response"])
        self.next_index = 0
        self.pub = self.create_publisher(SampleBlock, common.GROUND, common.DATA_QOS)
        self.create_subscription(Step, common.STEP, self.on_step, common.DATA_QOS)

    def on_step(self, msg) -> None:
        while self.next_index <= msg.index:
            x, theta = self.source.next()
            self.pub.publish(common.make_block(self.Block, self.next_index, self.fs, ("x", "theta"), ("m", "rad"),
                                               (x, theta), "ground_playback"))
            self.next_index += 1


def main(args=None) -> int:
    return common.run_node(GroundPlayback, args)
