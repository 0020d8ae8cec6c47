"""The acausal optimum xi (the paper's Eq. for xi) and its weight W_p = 1/xi.

    xi(f) = (eta_disp^-2 + eta_dist^-2 + eta_sens^-2)^(-1/2)

It is the residual a non-causal filter could reach by taking, at each
frequency, the best of the three noise sources; it lies below each of them,
and within 3 dB of the lowest where the others are far above.

Examples
--------
>>> import numpy as np
>>> round(float(acausal_optimum(np.array([1.0]), np.array([1.0]), np.array([1.0]))[0]) ** 2, 12)
0.333333333333
"""
from __future__ import annotations

import numpy as np


def acausal_optimum(eta_dist, eta_disp, eta_sens) -> np.ndarray:
    """xi from the three ASDs (same units), element-wise."""
    d, p, s = (np.asarray(a, dtype=float) for a in (eta_dist, eta_disp, eta_sens))
    return (d**-2 + p**-2 + s**-2) ** -0.5
