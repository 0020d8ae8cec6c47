"""The ISI x-theta platform discretised exactly (zero-order hold) at the node rate.

Inputs [x_g (m), theta_g (rad), F_x (N), tau_y (N m)], held over each sample;
outputs [x, theta] (m, rad), the platform's inertial motion.  Ground and
actuator paths share the state of :meth:`IsiModel.ground_to_platform`
(positions and ground-corrected velocities), so one model carries both.

Examples
--------
>>> from offline_opt.configuration import load_configuration
>>> plat = DiscretePlatform(load_configuration("omnisens").isi, fs=1024.0)
>>> import numpy as np
>>> dc = plat.C @ np.linalg.solve(np.eye(4) - plat.A, plat.B)   # static gain
>>> bool(np.allclose(dc[:, :2], np.eye(2), atol=1e-9))   # the platform follows a ground step
True
"""
from __future__ import annotations

import numpy as np
import scipy.signal

from .isi import IsiModel, IsiParams


class DiscretePlatform:
    def __init__(self, params: IsiParams, fs: float):
        isi = IsiModel(params)
        g, a = isi.ground_to_platform(), isi.actuator_to_platform()
        B = np.hstack([g.B, a.B])
        Ad, Bd, Cd, _, _ = scipy.signal.cont2discrete((g.A, B, g.C, np.zeros((2, 4))), 1.0 / fs, method="zoh")
        self.A, self.B, self.C = Ad, Bd, Cd
        self.fs = float(fs)
        self.state = np.zeros(self.A.shape[0])

    def reset(self) -> None:
        self.state[:] = 0.0

    def output(self) -> np.ndarray:
        """[x, theta] at the current sample (no feedthrough: the ISI is strictly proper)."""
        return self.C @ self.state

    def advance(self, x_g: float, theta_g: float, force: float, torque: float) -> None:
        """Move to the next sample with these inputs held over the interval."""
        self.state = self.A @ self.state + self.B @ np.array([x_g, theta_g, force, torque])

    def step(self, x_g: float, theta_g: float, force: float, torque: float) -> np.ndarray:
        self.advance(x_g, theta_g, force, torque)
        return self.output()
