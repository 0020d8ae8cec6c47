"""Tabulated spectra: log-log interpolation with the end slopes continued.

Examples
--------
>>> round(float(loglog_interp([10.0], [1.0, 100.0], [1.0, 1.0e-4])[0]), 12)   # f^-2
0.01
"""
from __future__ import annotations

import numpy as np


def loglog_interp(f_hz, table_f, table_asd) -> np.ndarray:
    """Log-log linear interpolation with the end slopes extended."""
    lf, la = np.log(np.asarray(table_f, float)), np.log(np.asarray(table_asd, float))
    x = np.log(np.asarray(f_hz, dtype=float))
    y = np.interp(x, lf, la)
    lo_slope = (la[1] - la[0]) / (lf[1] - lf[0])
    hi_slope = (la[-1] - la[-2]) / (lf[-1] - lf[-2])
    y = np.where(x < lf[0], la[0] + lo_slope * (x - lf[0]), y)
    y = np.where(x > lf[-1], la[-1] + hi_slope * (x - lf[-1]), y)
    return np.exp(y)
