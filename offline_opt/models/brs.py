"""Beam Rotation Sensor (BRS) with an interferometric readout: tilt self-noise.

A beam balance of moment of inertia I on a flexure of stiffness kappa =
I (2 pi f0)^2 with loss angle 1/Q.  The beam is inertial above f0, so the
readout sees the platform tilt through R(s) = -I s^2 / (I s^2 + c s + kappa).
Referred to the platform ("inertial-equivalent")::

    readout: n_r |I s^2 + c s + kappa| / (I omega^2),  n_r = sqrt(2) n_hoqi / (2 r_arm)
    thermal: tau / (I omega^2),  tau^2 = 4 k_B T kappa / (Q omega)   (structural loss)

Only these two terms, as in the paper (it leaves out the limits of fielded
BRSs to compare like with like).  ``c`` damps the mode to ``mode_q`` in the
referral only, as for the OmniSens reference mass.

Figures (all in the config, each with its source line): the shipped values are
the CRS's (M. P. Ross's compact rotation sensor with the interferometric
readout the paper's upgraded BRS follows; mpross/CRS-Analysis, CRSSpec_RSI.m):
I = 0.0941 kg m^2, f0 = 17.8 mHz, Q = 294, arm 0.1524 m, T = 293 K.  No public
figure of the upgraded BRS itself was found.

Examples
--------
>>> p = BrsParams(I_beam=0.0941, period_s=56.18, q_flexure=294.0, arm_m=0.1524,
...               temperature=293.0, mode_q=10.0)
>>> tilt = brs_tilt_noise_asd(p, [0.1], readout_asd=[2.0e-14])
>>> 1e-14 < float(tilt[0]) < 1e-11
True
"""
from __future__ import annotations

import dataclasses

import numpy as np

from offline_opt.config import Sources, require_positive
from .reference_mass import K_BOLTZMANN


@dataclasses.dataclass(frozen=True, kw_only=True)
class BrsParams:
    I_beam: float  #: beam moment of inertia, kg m^2
    period_s: float  #: free resonance period, s
    q_flexure: float  #: flexure quality factor (structural loss 1/Q)
    arm_m: float  #: distance of each interferometric readout from the pivot, m
    temperature: float  #: K
    mode_q: float = 10.0  #: Q given to the mode in the noise referral (ours)
    sources: Sources = Sources()

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "I_beam", "period_s", "q_flexure", "arm_m", "temperature", "mode_q")


def brs_thermal_torque_asd(p: BrsParams, f_hz) -> np.ndarray:
    """Flexure thermal torque, N m/sqrt(Hz)."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    kappa = p.I_beam * (2 * np.pi / p.period_s) ** 2
    return np.sqrt(4 * K_BOLTZMANN * p.temperature * kappa / (p.q_flexure * w))


def brs_tilt_noise_asd(p: BrsParams, f_hz, readout_asd) -> np.ndarray:
    """Inertial-equivalent tilt noise in rad/sqrt(Hz) (readout and flexure thermal, in power)."""
    f = np.asarray(f_hz, dtype=float)
    s = 2j * np.pi * f
    w0 = 2 * np.pi / p.period_s
    kappa = p.I_beam * w0**2
    c = np.sqrt(kappa * p.I_beam) / p.mode_q
    inertial = p.I_beam * np.abs(s) ** 2
    readout = np.sqrt(2) * np.asarray(readout_asd) / (2 * p.arm_m) * np.abs(p.I_beam * s**2 + c * s + kappa) / inertial
    thermal = brs_thermal_torque_asd(p, f) / inertial
    return np.hypot(readout, thermal)
