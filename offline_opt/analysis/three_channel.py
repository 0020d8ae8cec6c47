"""Each instrument's self-noise from three co-located ones: the three-channel method of Sleeman et al. (2006).

Three instruments i, j, k record one common motion s with responses h and independent self-noises n:
x_i = h_i s + n_i.  From the cross spectra P_ab = E[conj(X_a) X_b] (Welch averages), instrument i's noise is

    N_i = P_ii - P_ji P_ik / P_jk

(Sleeman, van Wettum and Trampert, "Three-channel correlation analysis: a new technique to measure
instrumental noise of digitizers and seismic sensors", BSSA 96(1), 258-271, 2006), with no
assumption on the responses beyond their being linear.  Its real part is returned as it is, negative
values included: where the noise is far below the common signal the estimate's own scatter wins, and
a bin can come out below zero.  Averaging bins first (a band's mean) and judging the mean keeps the
estimate unbiased; clipping each bin would not.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> s = rng.standard_normal(2**16)
>>> x = [s + level * rng.standard_normal(s.size) for level in (0.1, 0.2, 0.3)]
>>> f, noise = self_noise_psd(x, fs=1.0, nperseg=256)
>>> [round(float(np.median(n) / (2 * level**2)), 1) for n, level in zip(noise, (0.1, 0.2, 0.3))]
[1.0, 1.0, 1.0]
"""
from __future__ import annotations

import numpy as np


def self_noise_psd(series, fs: float, nperseg: int, prewhiten: int = 0):
    """(f_hz, [N_1, N_2, N_3]): each of three series' self-noise PSD (one-sided, unit^2/Hz).

    ``prewhiten = d``: the cross spectra are taken of the d-th differences and the estimates divided by
    |2 sin(pi f / fs)|^(2 d) after (as :class:`~offline_opt.analysis.streaming_welch.StreamingWelch`): a
    noise that rises steeply to low frequencies (an inertial sensor's, below 0.1 Hz) would otherwise leak
    through the Hann window's sidelobes into the bands above it, unequally in the three.  One linear filter
    on all three series leaves the method exact.
    """
    import scipy.signal

    from .streaming_welch import difference_gain

    x = [np.diff(np.asarray(s, float), n=prewhiten) if prewhiten else np.asarray(s, float) for s in series]
    if len(x) != 3:
        raise ValueError(f"the three-channel method needs three series, got {len(x)}")
    if len({s.size for s in x}) != 1 or x[0].size < nperseg:
        raise ValueError(f"the series must be of one length, at least one segment ({nperseg}); got "
                         f"{[s.size for s in x]}")

    def csd(a, b):
        # the differences undetrended: a mean taken out of a blue series leaks its high band into the lowest
        # bins, which the difference's gain then raises (StreamingWelch); a drift below the first bin is the
        # same signal in all three and leaves the method's difference of cross spectra
        return scipy.signal.csd(x[a], x[b], fs=fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                                detrend=False if prewhiten else "constant")

    f = csd(0, 0)[0]
    p = {(a, b): csd(a, b)[1] for a in range(3) for b in range(3)}
    out = []
    for i in range(3):
        j, k = [c for c in range(3) if c != i]
        with np.errstate(divide="ignore", invalid="ignore"):
            n = np.real(p[i, i] - p[j, i] * p[i, k] / p[j, k])
        out.append(n)
    if prewhiten:
        gain = difference_gain(f, fs, prewhiten)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = [np.where(gain > 0, n / gain, np.nan) for n in out]
    return f, out
