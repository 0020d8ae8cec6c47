"""t360_sensor: T360 horizontal seismometer: inertial x, with the tilt coupling; publishes on common.T360 (see offline_opt.models.emulation)."""
from __future__ import annotations

from . import common
from .sensor_node import SensorNode


class T360Sensor(SensorNode):
    node_name = "t360_sensor"
    topic = common.T360
    kind = "t360"
    needs_ground = False

    def make_emulator(self, cfg, fs, seed, calibration, name):
        from offline_opt.models.emulation import inertial_x_emulator

        return inertial_x_emulator(cfg, fs, seed, name, calibration=calibration[0])


def main(args=None) -> int:
    return common.run_node(T360Sensor, args)
