"""The shared body of the sensor-emulation nodes: platform (and ground) motion in, instrument output out.

Each sensor publishes sample k on its topic once it has platform sample k
(and, for the HoQI, ground sample k), with its seeded self-noise.  ``huddle_index`` 0-2 (composed runs
only: the node's name comes from it): one of a huddle test's three sensors of this kind, named
``<node>_huddle<i>``, publishing on /huddle/<kind>_<i>, with noise streams of its own.  ``excitation`` (an
ExcitationSpec's JSON, as plant_sim's): the values of this instrument's channels (e.g. omnisens_x) are
added to its output, sample k to sample k; the plant records them on /excitation.  With the configuration's
``chain.response: instrument`` the node emits what the instrument outputs (volts: its response and its ADC,
:func:`offline_opt.models.emulation.sensor_chain`), the excitation added before the response, as a
calibration drive would; a huddle's sensors stay in SI (the huddle analysis reads inertial-equivalent units).
"""
from __future__ import annotations

from rclpy.node import Node

from . import common


class SensorNode(Node):
    DEFAULTS = {"config": "omnisens", "fs": 1024.0, "seed": 0, "calibration": [1.0, 1.0], "huddle_index": -1,
                "excitation": ""}
    node_name = ""
    topic = ""
    kind = ""  #: the instrument's name: its noise streams' and its huddle topic's
    needs_ground = False

    def __init__(self, params: dict | None = None):
        huddle = int((params or {}).get("huddle_index", -1))
        name = self.node_name if huddle < 0 else f"{self.node_name}_huddle{huddle}"
        super().__init__(name, parameter_overrides=common.overrides(params))
        from msgs_schema.msg import SampleBlock

        from offline_opt.models.configuration import load_configuration
        from offline_opt.models.emulation import sensor_chain
        from offline_opt.runtime.excitation import Excitation, ExcitationSpec, sensor_channel

        p = common.declare(self, self.DEFAULTS)
        self.Block = SampleBlock
        self.fs = float(p["fs"])
        if huddle >= 0:
            self.topic = common.huddle_topic(self.kind, huddle)
        cfg = load_configuration(p["config"])
        self.emulator = self.make_emulator(cfg, self.fs, int(p["seed"]), [float(c) for c in p["calibration"]],
                                           self.kind if huddle < 0 else f"{self.kind}.huddle{huddle}")
        self.chain = (sensor_chain(cfg, self.kind, self.emulator.channels, self.fs, int(p["seed"])) if huddle < 0
                      else None)
        self.platform: dict[int, tuple] = {}
        self.ground: dict[int, tuple] = {}
        self.k = 0
        em = self.emulator
        self.excitation, self._excited = None, ()
        spec = ExcitationSpec.from_json(p["excitation"])
        mine = tuple(c for c in (spec.sensor_channels() if spec else ()) if sensor_channel(c)[0] == self.kind)
        if mine and huddle < 0:  # a huddle's sensors are not excited: they measure their own noise
            self.excitation = Excitation(spec, self.fs, int(p["seed"]), channels=mine)
            self._excited = tuple(em.channels.index(sensor_channel(c)[1]) for c in mine)
        units = em.units if self.chain is None else self.chain.units
        self.pub = common.BlockPublisher(self, SampleBlock, self.topic, self.fs, em.channels, units, self.node_name)
        common.subscribe(self, SampleBlock, common.PLATFORM, self.on_platform)
        if self.needs_ground:
            common.subscribe(self, SampleBlock, common.GROUND, self.on_ground)

    def make_emulator(self, cfg, fs, seed, calibration, name):
        """The instrument; ``name`` names its noise streams (the same name and seed, the same noise)."""
        raise NotImplementedError

    def on_platform(self, msg) -> None:
        if self.k == 0 and not self.platform and msg.first_index > 0:
            # Started late (restarted after a crash): begin at the first sample the graph still sends,
            # rather than wait for sample 0 forever.
            self.k = int(msg.first_index)
            self.ground = {i: v for i, v in self.ground.items() if i >= self.k}
            if self.excitation is not None:
                self.excitation.skip_to(self.k)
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
            if self.excitation is not None:  # the excitation of sample k, added to what the instrument reads
                out = list(out)
                for where, value in zip(self._excited, self.excitation.next()):
                    out[where] += value
            if self.chain is not None:
                out = self.chain.convert(out)
            self.pub.publish(k, out)
            self.k += 1
