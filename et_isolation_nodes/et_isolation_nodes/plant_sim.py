"""plant_sim: the ISI x-theta platform, discretised exactly (zero-order hold) at fs.

Subscribes /ground/motion and /controller/command; publishes the platform's
inertial motion on /platform/motion.  Sample k is published once ground
sample k and the command of sample k-1 are in (the controller's one-sample
compute delay: the command computed from sample k-1 is held over [k, k+1)),
so the output does not depend on message timing.

``excitation`` (JSON of :class:`offline_opt.runtime.excitation.ExcitationSpec`, '' for none): a seeded
signal added to force_x and/or torque_y, sample k held over [k, k+1) with the command of sample k-1, and
published on /excitation with index k (with the values of its sensor channels, which the sensor nodes
add).  ``loop_closed`` false: the commands are waited for (the graph stays in step) but not applied, so
the platform is driven by the excitation and the ground alone (the controller's output switched off, as a
front end does to measure the open platform).  With the configuration's ``chain.response: instrument`` the
commands pass through its DACs first (drive, range, quantisation, AI filter:
:func:`offline_opt.models.emulation.command_dacs`); the excitation is added after them, at the actuators.
"""
from __future__ import annotations

from rclpy.node import Node

from . import common


class PlantSim(Node):
    DEFAULTS = {"config": "omnisens", "fs": 1024.0, "seed": 0, "excitation": "", "loop_closed": True}

    def __init__(self, params: dict | None = None):
        super().__init__("plant_sim", parameter_overrides=common.overrides(params))
        from msgs_schema.msg import SampleBlock

        from offline_opt.models.configuration import load_configuration
        from offline_opt.models.emulation import command_dacs
        from offline_opt.plant.discretise import sampled_platform
        from offline_opt.runtime.excitation import ACTUATOR_CHANNELS, Excitation, ExcitationSpec

        p = common.declare(self, self.DEFAULTS)
        self.Block = SampleBlock
        self.fs = float(p["fs"])
        cfg = load_configuration(p["config"])
        self.platform = sampled_platform(cfg.isi, self.fs)
        self.dacs = command_dacs(cfg, self.fs, int(p["seed"]))
        self.ground: dict[int, tuple] = {}
        self.commands: dict[int, tuple] = {-1: (0.0, 0.0)}
        self.k = 0
        self.loop_closed = bool(p["loop_closed"])
        spec = ExcitationSpec.from_json(p["excitation"])
        self.excitation = Excitation(spec, self.fs, int(p["seed"])) if spec is not None else None
        #: (the value's place in /excitation, the actuator it adds to: 0 force_x, 1 torque_y); a sensor channel's
        #: value is added by its sensor node, and only recorded here
        self._excited = tuple((j, list(ACTUATOR_CHANNELS).index(c)) for j, c in enumerate(spec.channels)
                              if c in ACTUATOR_CHANNELS) if spec else ()
        self.excitation_pub = (common.BlockPublisher(self, SampleBlock, common.EXCITATION, self.fs, spec.channels,
                                                     spec.units(), "plant_sim") if spec is not None else None)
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
            command = self.commands.pop(k - 1)
            if self.dacs is not None:
                command = (self.dacs[0].convert(command[0]), self.dacs[1].convert(command[1]))
            drive = list(command) if self.loop_closed else [0.0, 0.0]
            if self.excitation is not None:
                e = self.excitation.next()
                for j, where in self._excited:
                    drive[where] += e[j]
                self.excitation_pub.publish(k, e)
            self.platform.advance(g[0], g[1], drive[0], drive[1])
            self.k += 1


def main(args=None) -> int:
    return common.run_node(PlantSim, args)
