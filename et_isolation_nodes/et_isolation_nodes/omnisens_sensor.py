"""omnisens_sensor: OmniSens reference mass: inertial x (with tilt coupling) and theta; publishes on common.OMNISENS (see offline_opt.models.emulation)."""
from __future__ import annotations

from . import common
from .sensor_node import SensorNode


class OmnisensSensor(SensorNode):
    node_name = "omnisens_sensor"
    topic = common.OMNISENS
    kind = "omnisens"
    needs_ground = False

    def make_emulator(self, cfg, fs, seed, calibration, name):
        from offline_opt.models.emulation import omnisens_emulator

        return omnisens_emulator(cfg, fs, seed, calibration=tuple(calibration[:2]), name=name)


def main(args=None) -> int:
    return common.run_node(OmnisensSensor, args)
