"""Second-order sections run one sample at a time: the filters of the controller's hot path.

Direct form II transposed with plain Python floats, which costs less per call than numpy on one sample.
"""
from __future__ import annotations

import numpy as np


class SosFilter:
    """Second-order sections, direct form II transposed, one sample at a time (plain floats: cheap per call).

    >>> f = SosFilter(np.array([[0.5, 0.5, 0.0, 1.0, 0.0, 0.0]]))
    >>> [f.step(1.0), f.step(1.0)]
    [0.5, 1.0]
    """

    def __init__(self, sos: np.ndarray):
        self.sections = [tuple(float(c) for c in row) for row in np.asarray(sos, float)]
        self.state = [[0.0, 0.0] for _ in self.sections]

    def reset(self) -> None:
        for z in self.state:
            z[0] = z[1] = 0.0

    def step(self, x: float) -> float:
        for (b0, b1, b2, _a0, a1, a2), z in zip(self.sections, self.state):
            y = b0 * x + z[0]
            z[0] = b1 * x - a1 * y + z[1]
            z[1] = b2 * x - a2 * y
            x = y
        return x
