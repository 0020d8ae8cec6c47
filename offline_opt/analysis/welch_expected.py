"""What a Welch estimate of a known spectrum should give: the spectrum seen through the window's kernel.

A Hann-windowed periodogram of N samples averages the true PSD over a few
bins around each frequency: E[P(f)] = int S(f - v) K(v) dv, K = |W(v)|^2 /
(fs sum w^2).  Near a sharp peak (the secondary microseism) the difference
from S(f) itself reaches about a dB at 32 s segments; comparing a measured
Welch ASD with the model's *expected* Welch ASD removes that bias and leaves
only the statistical spread.

Examples
--------
>>> import numpy as np
>>> flat = lambda f: np.full_like(np.asarray(f, float), 2.0)
>>> bool(np.allclose(expected_welch_psd(flat, fs=64.0, nperseg=256, f_hz=[1.0, 10.0]), 2.0, rtol=1e-3))
True
"""
from __future__ import annotations

import numpy as np
import scipy.signal


def expected_welch_psd(psd, fs: float, nperseg: int, f_hz, window: str = "hann", half_width_bins: int = 12,
                       oversample: int = 16) -> np.ndarray:
    """E[Welch one-sided PSD] at f_hz for a process of one-sided PSD ``psd(f)``."""
    w = scipy.signal.get_window(window, nperseg)
    n_fft = nperseg * oversample
    W = np.fft.fft(w, n_fft)
    kernel = np.abs(W) ** 2 / (fs * np.sum(w**2))  # integrates to 1 over one period of v
    dv = fs / n_fft
    m = np.arange(-half_width_bins * oversample, half_width_bins * oversample + 1)
    k = kernel[m % n_fft] * dv
    k /= k.sum()
    f = np.asarray(f_hz, float)
    v = m * dv
    fv = np.abs(f[:, None] - v[None, :])  # a one-sided PSD seen from negative frequencies folds back
    vals = np.asarray(psd(np.maximum(fv, dv).ravel()), float).reshape(fv.shape)
    return vals @ k
