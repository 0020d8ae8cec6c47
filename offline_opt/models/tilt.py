"""Tilt-to-translation coupling of a horizontal inertial sensor.

Sign convention: x along the platform's x axis, theta a right-handed rotation
about y (R_y).  A tilt theta turns part of gravity into the sensor's axis, so
a horizontal accelerometer reads x'' - g theta, and its displacement-
equivalent output is

    x_meas = x + T(s) theta,   T(s) = -g / s^2   (= +g/omega^2 on the j omega axis).

The sign flips for the y / theta_x pair.

Conditioning: an exact double pole at s = 0 makes Lyapunov equations and
Riccati solvers singular (the closed loop would have marginal, hidden modes
wherever H_x's zeros at 0 cancel it).  We move it to two distinct real
poles, -eps and -2 eps with eps = 2 pi ``eps_hz`` and eps_hz = 1e-4 Hz, two
decades below the lowest design frequency (10 mHz).  Distinct, because a
double pole is a Jordan block whose computed eigenvalues scatter by
sqrt(machine eps * |A|) ~ 1e-4 rad/s, which is the size of the stability
margin.  At 10 mHz the magnitude error is 10 log10((1 + x^2)(1 + 4 x^2)),
x = eps/omega, = 0.002 dB and the phase error atan(x) + atan(2x) = 1.7
degrees; both fall as 1/omega^2 and 1/omega above.  No pole at 0 is left
anywhere in the generalized plant.

Examples
--------
>>> import numpy as np
>>> T = tilt_coupling_ss(g=9.81, eps_hz=1.0e-4)
>>> h = T.freqresp([1.0])[0, 0, 0]
>>> bool(np.isclose(h.real, 9.81 / (2 * np.pi) ** 2, rtol=1e-6)), bool(abs(h.imag) < 1e-4)
(True, True)
"""
from __future__ import annotations

import numpy as np

from offline_opt.statespace import StateSpace, zpk_to_ss


def tilt_coupling(f_hz, g: float) -> np.ndarray:
    """Exact T(j omega) = -g / (j omega)^2."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    return -g / s**2


def tilt_coupling_ss(g: float, eps_hz: float) -> StateSpace:
    """Regularised T(s) = -g / ((s + eps)(s + 2 eps)) as a state-space model."""
    eps = 2 * np.pi * eps_hz
    return zpk_to_ss([], [-eps, -2 * eps], -g)


def tilt_coupling_regularised(f_hz, g: float, eps_hz: float) -> np.ndarray:
    """The same on the j omega axis."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    eps = 2 * np.pi * eps_hz
    return -g / ((s + eps) * (s + 2 * eps))


def tilt_coupling_sos(g: float, eps_hz: float, fs: float) -> np.ndarray:
    """The regularised T(s) by the bilinear transform at fs, as second-order sections.

    Built from its poles and gain (it has no zeros), not through a polynomial: the low-frequency gain
    g/(2 eps^2) makes scipy warn about "badly conditioned" numerators of a form we never use.
    """
    import scipy.signal

    eps = 2 * np.pi * eps_hz
    return scipy.signal.zpk2sos(*scipy.signal.bilinear_zpk([], [-eps, -2 * eps], -g, fs))

