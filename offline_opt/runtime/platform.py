"""The ISI x-theta platform as a sampled linear system, stepped one sample at a time (numpy only).

Inputs [x_g (m), theta_g (rad), F_x (N), tau_y (N m)], held over each sample; outputs [x, theta] (m, rad),
the platform's inertial motion.  The matrices come from the exact zero-order-hold discretisation of the
ISI model (:func:`offline_opt.plant.discretise.sampled_platform` builds this object from a configuration).

Examples
--------
>>> import numpy as np
>>> plat = DiscretePlatform(np.eye(1) * 0.5, np.ones((1, 4)), np.ones((2, 1)), fs=1.0)
>>> plat.step(1.0, 0.0, 0.0, 0.0).tolist()
[1.0, 1.0]
"""
from __future__ import annotations

import numpy as np


class DiscretePlatform:
    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, fs: float):
        self.A, self.B, self.C = np.asarray(A, float), np.asarray(B, float), np.asarray(C, float)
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
