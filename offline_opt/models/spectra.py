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


def band_rms_binned(freq, asd, lo: float, hi: float) -> float:
    """RMS over lo..hi Hz of an ASD on a uniform grid of bins (a Welch estimate): each bin's PSD times the
    part of its width [f - df/2, f + df/2] inside the band.

    The trapezoid between bin centres leaves out the band's edges, up to a bin on each side: on a red
    spectrum the lower edge holds most of the power (0.1-0.125 Hz of 0.1-0.5 Hz with 32 s segments).

    >>> f = np.arange(1, 101) * 0.5                    # 0.5 Hz bins
    >>> round(band_rms_binned(f, np.full(f.size, 2.0), 1.1, 3.6) ** 2, 12)   # white: S (hi - lo)
    10.0
    """
    f, a = np.asarray(freq, float), np.asarray(asd, float)
    df = f[1] - f[0]
    if not np.allclose(np.diff(f), df, rtol=1e-9, atol=0):
        raise ValueError("band_rms_binned needs a uniform frequency grid")
    overlap = np.clip(np.minimum(f + df / 2, hi) - np.maximum(f - df / 2, lo), 0.0, None)
    return float(np.sqrt(np.sum(a ** 2 * overlap)))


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
