"""What each instrument emits, given the platform's and the ground's motion: response plus seeded self-noise.

Numpy only: the noise streams (:class:`~offline_opt.runtime.colored_noise.ColoredNoise`) and the tilt
coupling's sections come in ready-made (:mod:`offline_opt.models.emulation` builds them from a
configuration).

* HoQI (a pair on the platform, :class:`HoqiEmulator`): platform-to-ground displacement x - x_g (m) and,
  from the pair's difference over the lever arm, theta - theta_g (rad), each with its readout noise.
* Horizontal inertial sensors (OmniSens x, T360; :class:`InertialXEmulator`): the inertial-equivalent
  displacement x + T theta, T = -g/s^2 the tilt coupling (by Tustin), plus the inertial x self-noise.
* Tilt sensors (OmniSens theta, BRS; :class:`InertialThetaEmulator`): theta plus the inertial theta
  self-noise.

Outputs are ``calibration`` instrument units per SI unit (1.0: SI); the controller divides by the same
factors.  The instruments' own transfer functions inside their band are not modelled: each emits the
inertial-equivalent signal the optimiser assumed, scaled.

Examples
--------
>>> import numpy as np
>>> from offline_opt.runtime.colored_noise import ColoredNoise
>>> quiet = lambda seed: ColoredNoise(lambda f: np.full_like(f, 1e-15), 256.0, seed, taps=2**10)
>>> hoqi = HoqiEmulator(quiet(1), quiet(2))
>>> x_rel, theta_rel = hoqi.sample((1.0e-6, 0.0), (0.0, 0.0))
>>> bool(abs(x_rel - 1.0e-6) < 1.0e-12)
True
"""
from __future__ import annotations

from .sos import SosFilter


class HoqiEmulator:
    name = "hoqi"
    channels = ("x", "theta")
    units = ("m", "rad")

    def __init__(self, noise_x, noise_theta, calibration=(1.0, 1.0)):
        self.noise = (noise_x, noise_theta)
        self.calibration = calibration

    def sample(self, platform, ground) -> tuple[float, float]:
        return ((platform[0] - ground[0] + self.noise[0].next()) * self.calibration[0],
                (platform[1] - ground[1] + self.noise[1].next()) * self.calibration[1])


class InertialXEmulator:
    channels = ("x",)
    units = ("m",)

    def __init__(self, name: str, noise, tilt_sos, calibration: float = 1.0):
        self.name = name
        self.noise = noise
        self.tilt = SosFilter(tilt_sos)
        self.calibration = calibration

    def sample(self, platform, ground=None) -> tuple[float]:
        return ((platform[0] + self.tilt.step(platform[1]) + self.noise.next()) * self.calibration,)


class InertialThetaEmulator:
    channels = ("theta",)
    units = ("rad",)

    def __init__(self, name: str, noise, calibration: float = 1.0):
        self.name = name
        self.noise = noise
        self.calibration = calibration

    def sample(self, platform, ground=None) -> tuple[float]:
        return ((platform[1] + self.noise.next()) * self.calibration,)


class OmnisensEmulator:
    """OmniSens: x (with tilt coupling) and theta from one reference mass, independent noise per channel."""

    name = "omnisens"
    channels = ("x", "theta")
    units = ("m", "rad")

    def __init__(self, x: InertialXEmulator, theta: InertialThetaEmulator):
        self._x, self._theta = x, theta

    def sample(self, platform, ground=None) -> tuple[float, float]:
        return self._x.sample(platform) + self._theta.sample(platform)
