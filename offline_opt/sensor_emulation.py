"""What each instrument emits, given the platform's and the ground's motion: response plus seeded self-noise.

* HoQI (a pair on the platform, :class:`HoqiEmulator`): platform-to-ground
  displacement x - x_g (m) and, from the pair's difference over the lever
  arm, theta - theta_g (rad), each with the HoQI readout noise
  (``hoqi_asd`` and ``hoqi_asd / lever``).
* Horizontal inertial sensors (OmniSens x, T360; :class:`InertialXEmulator`):
  the inertial-equivalent displacement x + T theta, T = -g/s^2 the tilt
  coupling (``tilt.py``, discretised by Tustin), plus the configuration's
  inertial x self-noise.
* Tilt sensors (OmniSens theta, BRS; :class:`InertialThetaEmulator`): theta plus
  the inertial theta self-noise.

Outputs are ``calibration`` instrument units per SI unit (1.0 by default:
SI); the controller divides by the same factors.  The instruments'
own transfer functions inside their band (the reference mass's readout
dynamics, the T360's velocity response) are not modelled: each emits the
inertial-equivalent signal the optimiser assumed, scaled.  Every noise
stream is seeded by (seed, instrument, channel).

Examples
--------
>>> from offline_opt.configuration import load_configuration
>>> hoqi = HoqiEmulator(load_configuration("omnisens"), fs=256.0, seed=3, taps=2**10)
>>> x_rel, theta_rel = hoqi.sample((1.0e-6, 0.0), (0.0, 0.0))
>>> bool(abs(x_rel - 1.0e-6) < 1.0e-9)
True
"""
from __future__ import annotations

import numpy as np

from .colored_noise import ColoredNoise, stream_seed
from .configuration import Configuration
from .filter_file import SosFilter
from .noise_models import NoiseModels
from .tilt import tilt_coupling_sos


class HoqiEmulator:
    name = "hoqi"
    channels = ("x", "theta")
    units = ("m", "rad")

    def __init__(self, cfg: Configuration, fs: float, seed: int, taps: int = 2**18, calibration=(1.0, 1.0)):
        m = NoiseModels(cfg)
        lever = cfg.sensors.displacement_lever_arm_m
        self.noise = (ColoredNoise(m.hoqi, fs, stream_seed(seed, "hoqi.x"), taps),
                      ColoredNoise(lambda f: m.hoqi(f) / lever, fs, stream_seed(seed, "hoqi.theta"), taps))
        self.calibration = calibration

    def sample(self, platform, ground) -> tuple[float, float]:
        return ((platform[0] - ground[0] + self.noise[0].next()) * self.calibration[0],
                (platform[1] - ground[1] + self.noise[1].next()) * self.calibration[1])


class InertialXEmulator:
    channels = ("x",)
    units = ("m",)

    def __init__(self, cfg: Configuration, fs: float, seed: int, name: str, taps: int = 2**18, calibration: float = 1.0):
        self.name = name
        m = NoiseModels(cfg)
        self.noise = ColoredNoise(lambda f: m.inertial_noise("x", f), fs, stream_seed(seed, f"{name}.x"), taps)
        self.tilt = SosFilter(tilt_coupling_sos(cfg.fit.g_tilt, cfg.fit.tilt_eps_hz, fs))
        self.calibration = calibration

    def sample(self, platform, ground=None) -> tuple[float]:
        return ((platform[0] + self.tilt.step(platform[1]) + self.noise.next()) * self.calibration,)


class InertialThetaEmulator:
    channels = ("theta",)
    units = ("rad",)

    def __init__(self, cfg: Configuration, fs: float, seed: int, name: str, taps: int = 2**18, calibration: float = 1.0):
        self.name = name
        m = NoiseModels(cfg)
        self.noise = ColoredNoise(lambda f: m.inertial_noise("theta", f), fs, stream_seed(seed, f"{name}.theta"), taps)
        self.calibration = calibration

    def sample(self, platform, ground=None) -> tuple[float]:
        return ((platform[1] + self.noise.next()) * self.calibration,)


class OmnisensEmulator:
    """OmniSens: x (with tilt coupling) and theta from one reference mass, independent noise per channel."""

    name = "omnisens"
    channels = ("x", "theta")
    units = ("m", "rad")

    def __init__(self, cfg: Configuration, fs: float, seed: int, taps: int = 2**18, calibration=(1.0, 1.0)):
        self._x = InertialXEmulator(cfg, fs, seed, "omnisens", taps, calibration[0])
        self._theta = InertialThetaEmulator(cfg, fs, seed, "omnisens", taps, calibration[1])

    def sample(self, platform, ground=None) -> tuple[float, float]:
        return self._x.sample(platform) + self._theta.sample(platform)


def ground_generators(cfg: Configuration, fs: float, seed: int, taps: int = 2**18):
    """Seeded x_g (m) and theta_g (rad) streams with the configuration's ground model ASDs."""
    m = NoiseModels(cfg)
    return (ColoredNoise(lambda f: m.ground("x", f), fs, stream_seed(seed, "ground.x"), taps),
            ColoredNoise(lambda f: m.ground("theta", f), fs, stream_seed(seed, "ground.theta"), taps))
