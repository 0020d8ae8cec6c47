"""OmniSens reference mass (the paper's Appendix A).

A mass m on a fibre of length p_l, with a second lever p_d between the lower
bending point and the centre of mass, and an elastic bending stiffness
kappa_el at the bottom.  Linearised about rest (the paper's equations of
motion, with l = p_l)::

    x_m / x_t   = g / (g + p_l s^2)
    phi_m / x_t = -s^2 kappa / ((g + p_l s^2)(I_m s^2 + kappa)),  kappa = kappa_el + p_d g m

The readout is differential (the cage is fixed to the platform)::

    dx / x_t = 1 - x_m / x_t              dx / phi_t = c_ls1
    (dy2 - dy1) / x_t = 2 p_r phi_m / x_t   (dy2 - dy1) / phi_t = -2 p_r

The paper's model is undamped, which puts a zero-width notch (pendulum) and
peak (tilt mode) in the inertial-equivalent noise: they carry no power, but
no finite-order colouring filter can follow them.  We damp both modes to
``mode_q`` (default 10, as a readout-based damping loop would) in the noise
referral; away from the modes nothing changes.

The paper leaves p_r and c_ls1 open.  We take

* ``c_ls1 = p_l``: the horizontal sensors read at the height of the mass, so
  the inertial-equivalent tilt coupling of dx is (g + p_l s^2)/(p_l s^2) *
  p_l = g/s^2 + p_l: the universal g/omega^2 tilt coupling that the
  generalized plant carries in T_theta->x (plus a rigid lever p_l);
* ``p_r = sqrt(I_m / m) = 0.5 m``: the vertical sensors sit at the mass's
  radius of gyration, the natural arm for a mass whose inertia is in its rim.

Noise: the thermal torque of the fibre, S_tau = 4 k_B T phi_eff kappa_el/omega
[(N m)^2/Hz], and the HoQI readout noise on every sensor.  Referred to the
platform ("inertial-equivalent", the form the generalized plant needs)::

    x:     n_hoqi / |dx/x_t|                                                  (modes damped, see below)
    theta: sqrt((sqrt(2) n_hoqi / (2 p_r))^2 + (tau / |kappa - I_m omega^2|)^2)   (modes damped, see below)

(the sqrt(2): dy2 - dy1 adds two independent readouts).  The translation
noise is the readout alone: the paper's model does not couple torque into dx.

Examples
--------
>>> p = ReferenceMassParams(g=9.834, p_l=0.7, p_d=-1.8e-4, kappa_el=0.019, m=3.8,
...                         I_m=0.95, phi_eff=1.0e-6, temperature=293.0)
>>> rm = ReferenceMass(p)
>>> round(rm.pendulum_hz, 3), round(rm.tilt_hz, 4)
(0.597, 0.0181)
>>> f"{float(rm.thermal_torque_asd([0.1])[0]):.2e}"
'2.21e-14'
"""
from __future__ import annotations

import dataclasses

import numpy as np

from offline_opt.config import Sources, require_positive

K_BOLTZMANN = 1.380649e-23  # J/K, exact (SI 2019)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ReferenceMassParams:
    g: float  #: the paper's Table: 9.834 m/s^2
    p_l: float  #: pendulum length, m
    p_d: float  #: second lever (negative: centre of mass above the bending point), m
    kappa_el: float  #: bottom bending stiffness, N m/rad
    m: float  #: mass, kg
    I_m: float  #: moment of inertia, kg m^2
    phi_eff: float  #: effective loss angle, rad
    temperature: float  #: K
    mode_q: float = 10.0  #: quality factor given to both modes in the noise referral (ours)
    p_r: float | None = None  #: vertical-sensor arm, m (default sqrt(I_m/m))
    c_ls1: float | None = None  #: horizontal-sensor height below the top bending point, m (default p_l)
    sources: Sources = Sources()

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "g", "p_l", "kappa_el", "m", "I_m", "phi_eff", "temperature", "mode_q")
        if self.p_r is not None:
            require_positive(where, prefix, self, "p_r")
        if self.c_ls1 is not None:
            require_positive(where, prefix, self, "c_ls1")
        if self.kappa_el + self.p_d * self.g * self.m <= 0:
            from offline_opt.config import ConfigError
            raise ConfigError(f"{where}: {prefix}.p_d: kappa_el + p_d g m must be > 0 (the mass would topple)")


class ReferenceMass:
    """Transfer functions and noise of the OmniSens reference mass."""

    def __init__(self, params: ReferenceMassParams):
        self.params = p = params
        self.kappa = p.kappa_el + p.p_d * p.g * p.m
        self.p_r = p.p_r if p.p_r is not None else float(np.sqrt(p.I_m / p.m))
        self.c_ls1 = p.c_ls1 if p.c_ls1 is not None else p.p_l
        self.pendulum_hz = float(np.sqrt(p.g / p.p_l) / (2 * np.pi))
        self.tilt_hz = float(np.sqrt(self.kappa / p.I_m) / (2 * np.pi))

    def _s(self, f_hz):
        return 2j * np.pi * np.asarray(f_hz, dtype=float)

    def xm_over_xt(self, f_hz):
        s, p = self._s(f_hz), self.params
        return p.g / (p.g + p.p_l * s**2)

    def phim_over_xt(self, f_hz):
        s, p = self._s(f_hz), self.params
        return -(s**2) * self.kappa / ((p.g + p.p_l * s**2) * (p.I_m * s**2 + self.kappa))

    def dx_over_xt(self, f_hz):
        return 1.0 - self.xm_over_xt(f_hz)

    def dx_over_phit(self, f_hz):
        return np.full(np.shape(f_hz), self.c_ls1, dtype=complex)

    def dy_over_xt(self, f_hz):
        return 2 * self.p_r * self.phim_over_xt(f_hz)

    def dy_over_phit(self, f_hz):
        return np.full(np.shape(f_hz), -2 * self.p_r, dtype=complex)

    def thermal_torque_asd(self, f_hz) -> np.ndarray:
        """sqrt(4 k_B T phi_eff kappa_el / omega) in N m/sqrt(Hz)."""
        p = self.params
        w = 2 * np.pi * np.asarray(f_hz, dtype=float)
        return np.sqrt(4 * K_BOLTZMANN * p.temperature * p.phi_eff * p.kappa_el / w)

    def _damped_pendulum(self, f_hz):
        s, p = self._s(f_hz), self.params
        return p.p_l * s**2 / (p.g + np.sqrt(p.g * p.p_l) / p.mode_q * s + p.p_l * s**2)

    def _damped_tilt_denominator(self, f_hz):
        s, p = self._s(f_hz), self.params
        return self.kappa + np.sqrt(self.kappa * p.I_m) / p.mode_q * s + p.I_m * s**2

    def x_noise_asd(self, f_hz, readout_asd) -> np.ndarray:
        """Inertial-equivalent translation noise, m/sqrt(Hz)."""
        return np.asarray(readout_asd) / np.abs(self._damped_pendulum(f_hz))

    def theta_noise_asd(self, f_hz, readout_asd) -> np.ndarray:
        """Inertial-equivalent tilt noise, rad/sqrt(Hz)."""
        readout = np.sqrt(2) * np.asarray(readout_asd) / (2 * self.p_r)
        thermal = self.thermal_torque_asd(f_hz) / np.abs(self._damped_tilt_denominator(f_hz))
        return np.hypot(readout, thermal)
