"""brs_sensor: BRS rotation sensor: inertial theta; publishes on common.BRS (see offline_opt.sensor_emulation)."""
from __future__ import annotations

from . import common
from .sensor_node import SensorNode


class BrsSensor(SensorNode):
    node_name = "brs_sensor"
    topic = common.BRS
    needs_ground = False

    def make_emulator(self, cfg, fs, seed, calibration):
        from offline_opt.sensor_emulation import InertialThetaEmulator

        return InertialThetaEmulator(cfg, fs, seed, "brs", calibration=calibration[0])


def main(args=None) -> int:
    return common.run_node(BrsSensor, args)
