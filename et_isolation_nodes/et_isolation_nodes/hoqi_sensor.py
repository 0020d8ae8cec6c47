"""hoqi_sensor: HoQI pair: platform-to-ground x and theta; publishes on common.HOQI (see offline_opt.models.emulation)."""
from __future__ import annotations

from . import common
from .sensor_node import SensorNode


class HoqiSensor(SensorNode):
    node_name = "hoqi_sensor"
    topic = common.HOQI
    kind = "hoqi"
    needs_ground = True

    def make_emulator(self, cfg, fs, seed, calibration, name):
        from offline_opt.models.emulation import hoqi_emulator

        return hoqi_emulator(cfg, fs, seed, calibration=tuple(calibration[:2]), name=name)


def main(args=None) -> int:
    return common.run_node(HoqiSensor, args)
