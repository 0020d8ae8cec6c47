"""plant_sim: the ISI x-theta platform, discretised exactly (zero-order hold) at fs.

Subscribes /ground/motion and /controller/command; publishes the platform's
inertial motion on /platform/motion.  Sample k is published once ground
sample k and the command of sample k-1 are in (the controller's one-sample
compute delay: the command computed from sample k-1 is held over [k, k+1)),
so the output does not depend on message timing.
"""
from __future__ import annotations

from rclpy.node import Node

from . import common


class PlantSim(Node):
    DEFAULTS = {"config": "omnisens", "fs": 1024.0}

    def __init__(self, params: dict | None = None):
        super().__init__("plant_sim", parameter_overrides=common.overrides(params))
        from msgs_schema.msg import SampleBlock

        from offline_opt.models.configuration import load_configuration
        from offline_opt.plant.discretise import sampled_platform

        p = common.declare(self, self.DEFAULTS)
        self.Block = SampleBlock
        self.fs = float(p["fs"])
        self.platform = sampled_platform(load_configuration(p["config"]).isi, self.fs)
        self.ground: dict[int, tuple] = {}
        self.commands: dict[int, tuple] = {-1: (0.0, 0.0)}
        self.k = 0
        self.pub = common.BlockPublisher(self, SampleBlock, common.PLATFORM, self.fs, ("x", "theta"), ("m", "rad"),
                                         "plant_sim")
        common.subscribe(self, SampleBlock, common.GROUND, self.on_ground)
        common.subscribe(self, SampleBlock, common.COMMAND, self.on_command)

    def on_ground(self, msg) -> None:
        for i, v in common.block_samples(msg):
            self.ground[i] = v
        self.advance()

    def on_command(self, msg) -> None:
        for i, v in common.block_samples(msg):
            self.commands[i] = v
        self.advance()

    def advance(self) -> None:
        while self.k in self.ground and (self.k - 1) in self.commands:
            k = self.k
            self.pub.publish(k, self.platform.output())
            g = self.ground.pop(k)
            force, torque = self.commands.pop(k - 1)
            self.platform.advance(g[0], g[1], force, torque)
            self.k += 1


def main(args=None) -> int:
    return common.run_node(PlantSim, args)
