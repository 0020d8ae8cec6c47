"""Spectra reduced to numbers: the RMS of a one-sided ASD over a band, and the project's reporting bands.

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


#: The bands xi is reported in (``etiso models``): below, in and above the secondary microseism.
XI_BANDS = {"0.01-0.1": (0.01, 0.1), "0.1-0.5": (0.1, 0.5), "0.5-5": (0.5, 5.0)}
#: The bands the platform's motion is reported in (design prediction, ``etiso analyze``, the demo).
PLATFORM_BANDS = {"0.01-0.1": (0.01, 0.1), "0.1-0.5": (0.1, 0.5), "0.5-5": (0.5, 5.0), "5-100": (5.0, 100.0)}


def band_rms_of(asd, bands: dict, per_decade: int = 400) -> dict:
    """{band name: RMS} of the ASD function ``asd(f)`` over each band, on its own log grid (trapezoid in f).

    >>> round(band_rms_of(lambda f: np.full(np.shape(f), 2.0), {"1-5": (1.0, 5.0)})["1-5"], 9)
    4.0
    """
    out = {}
    for name, (lo, hi) in bands.items():
        f = np.logspace(np.log10(lo), np.log10(hi), max(int(per_decade * np.log10(hi / lo)), 2) + 1)
        out[name] = float(np.sqrt(np.trapezoid(np.asarray(asd(f), float) ** 2, f)))
    return out
