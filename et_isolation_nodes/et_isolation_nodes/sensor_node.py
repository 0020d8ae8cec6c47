"""The shared body of the sensor-emulation nodes: platform (and ground) motion in, instrument output out.

Each sensor publishes sample k on its topic once it has platform sample k
(and, for the HoQI, ground sample k), with its seeded self-noise.
"""
from __future__ import annotations

from rclpy.node import Node

from . import common


class SensorNode(Node):
    DEFAULTS = {"config": "omnisens", "fs": 1024.0, "seed": 0, "calibration": [1.0, 1.0]}
    node_name = ""
    topic = ""
    needs_ground = False

    def __init__(self, params: dict | None = None):
        super().__init__(self.node_name, parameter_overrides=common.overrides(params))
        from msgs_schema.msg import SampleBlock

        from offline_opt.models.configuration import load_configuration

        p = common.declare(self, self.DEFAULTS)
        self.Block = SampleBlock
        self.fs = float(p["fs"])
        self.emulator = self.make_emulator(load_configuration(p["config"]), self.fs, int(p["seed"]),
                                           [float(c) for c in p["calibration"]])
        self.platform: dict[int, tuple] = {}
        self.ground: dict[int, tuple] = {}
        self.k = 0
        em = self.emulator
        self.pub = common.BlockPublisher(self, SampleBlock, self.topic, self.fs, em.channels, em.units, self.node_name)
        common.subscribe(self, SampleBlock, common.PLATFORM, self.on_platform)
        if self.needs_ground:
            common.subscribe(self, SampleBlock, common.GROUND, self.on_ground)

    def make_emulator(self, cfg, fs, seed, calibration):
        raise NotImplementedError

    def on_platform(self, msg) -> None:
        if self.k == 0 and not self.platform and msg.first_index > 0:
            # Started late (restarted after a crash): begin at the first sample the graph still sends,
            # rather than wait for sample 0 forever.
            self.k = int(msg.first_index)
            self.ground = {i: v for i, v in self.ground.items() if i >= self.k}
        for i, v in common.block_samples(msg):
            self.platform[i] = v
        self.emit()

    def on_ground(self, msg) -> None:
        for i, v in common.block_samples(msg):
            if i >= self.k:
                self.ground[i] = v
        self.emit()

    def emit(self) -> None:
        em = self.emulator
        while self.k in self.platform and (not self.needs_ground or self.k in self.ground):
            k = self.k
            out = em.sample(self.platform.pop(k), self.ground.pop(k, None))
            self.pub.publish(k, out)
            self.k += 1
