"""From continuous time to the node rate: the platform by zero-order hold, the filters by Tustin.

* :func:`sampled_platform`: the ISI x-theta platform discretised exactly (ZOH) at fs; ground and
  actuator paths share the state of :meth:`IsiModel.ground_to_platform` (positions and ground-corrected
  velocities), so one model carries both.
* :func:`tustin_sos`: a SISO filter's second-order sections by the bilinear transform (no prewarping),
  built from its zeros, poles and gain.

Examples
--------
>>> from offline_opt.models.configuration import load_configuration
>>> plat = sampled_platform(load_configuration("omnisens").isi, fs=1024.0)
>>> import numpy as np
>>> dc = plat.C @ np.linalg.solve(np.eye(4) - plat.A, plat.B)   # static gain
>>> bool(np.allclose(dc[:, :2], np.eye(2), atol=1e-9))   # the platform follows a ground step
True
"""
from __future__ import annotations

import numpy as np
import scipy.signal

from offline_opt.models.isi import IsiModel, IsiParams
from offline_opt.runtime.platform import DiscretePlatform
from offline_opt.statespace import StateSpace, ss_to_zpk


def zoh_platform_matrices(params: IsiParams, fs: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the platform sampled at fs: inputs [x_g, theta_g, F_x, tau_y], outputs [x, theta]."""
    isi = IsiModel(params)
    g, a = isi.ground_to_platform(), isi.actuator_to_platform()
    B = np.hstack([g.B, a.B])
    Ad, Bd, Cd, _, _ = scipy.signal.cont2discrete((g.A, B, g.C, np.zeros((2, 4))), 1.0 / fs, method="zoh")
    return Ad, Bd, Cd


def sampled_platform(params: IsiParams, fs: float) -> DiscretePlatform:
    """The runtime's stepping platform for these ISI parameters at fs."""
    return DiscretePlatform(*zoh_platform_matrices(params, fs), fs=fs)


def tustin_sos(sys: StateSpace, fs: float) -> np.ndarray:
    """Second-order sections (n, 6) of a SISO system at fs by the bilinear transform of its zpk."""
    return tustin_sos_from_zpk(*ss_to_zpk(sys), fs)


def tustin_sos_from_zpk(zeros, poles, gain: float, fs: float) -> np.ndarray:
    """Second-order sections (n, 6) at fs of the continuous zpk (rad/s) by the bilinear transform."""
    zd, pd, kd = scipy.signal.bilinear_zpk(zeros, poles, gain, fs)
    return scipy.signal.zpk2sos(zd, pd, kd)
