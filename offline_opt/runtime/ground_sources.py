"""Ground motion played back one sample at a time: seeded model streams or a recorded series (numpy only).

Every source yields (x_g in m, theta_g in rad) per call of ``next()``.  The streams and records come in
ready-made: :func:`offline_opt.models.emulation.model_ground` builds the model's,
:func:`offline_opt.models.ground_records.miniseed_displacement` reads a MiniSEED record.

Examples
--------
>>> import numpy as np
>>> src = ArrayGround(np.array([1.0, 2.0]), theta=np.array([0.0, 0.5]))
>>> [src.next() for _ in range(3)]
[(1.0, 0.0), (2.0, 0.5), (1.0, 0.0)]
"""
from __future__ import annotations

import numpy as np

from offline_opt.errors import ConfigError


class ModelGround:
    """x_g and theta_g from two seeded streams."""

    def __init__(self, x_stream, theta_stream):
        self.gx, self.gt = x_stream, theta_stream

    def next(self) -> tuple[float, float]:
        return self.gx.next(), self.gt.next()


class ArrayGround:
    """A recorded x_g series (and optionally theta_g), repeated when it runs out; a stream fills in a missing theta."""

    def __init__(self, x: np.ndarray, theta=None, theta_source=None):
        if x.size == 0:
            raise ConfigError("the ground record holds no samples")
        self.x, self.theta, self.theta_source = x, theta, theta_source
        self.i = 0

    def next(self) -> tuple[float, float]:
        i = self.i % self.x.size
        self.i += 1
        th = self.theta[i] if self.theta is not None else self.theta_source.next()
        return float(self.x[i]), float(th)
