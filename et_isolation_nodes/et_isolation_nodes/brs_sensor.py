"""brs_sensor: BRS rotation sensor: inertial theta; publishes on common.BRS (see offline_opt.models.emulation)."""
from __future__ import annotations

from . import common
from .sensor_node import SensorNode


class BrsSensor(SensorNode):
    node_name = "brs_sensor"
    topic = common.BRS
    kind = "brs"
    needs_ground = False

    def make_emulator(self, cfg, fs, seed, calibration, name):
        from offline_opt.models.emulation import inertial_theta_emulator

        return inertial_theta_emulator(cfg, fs, seed, name, calibration=calibration[0])


def main(args=None) -> int:
    return common.run_node(BrsSensor, args)
