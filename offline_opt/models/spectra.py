"""Spectra reduced to numbers: the RMS of a one-sided ASD over a band.

Examples
--------
>>> import numpy as np
>>> f = np.linspace(0.0, 10.0, 1001)
>>> round(band_rms(f, np.full(f.size, 2.0), 1.0, 5.0), 6)   # 2/sqrt(Hz) over 4 Hz
4.0
"""
from __future__ import annotations

import numpy as np


def band_rms(freq, asd, lo: float, hi: float) -> float:
    """RMS over lo..hi Hz of a one-sided ASD on the grid ``freq`` (trapezoid in f)."""
    f, a = np.asarray(freq), np.asarray(asd)
    sel = (f >= lo) & (f <= hi)
    return float(np.sqrt(np.trapezoid(a[sel] ** 2, f[sel])))
