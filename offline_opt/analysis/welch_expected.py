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


class WelchKernel:
    """The kernel of :func:`expected_welch_psd` on its own grid, for many bins of one Welch grid at once.

    Every point at which :func:`expected_welch_psd` evaluates the PSD lies on
    the regular grid ``j * dv`` (dv = fs / (nperseg * oversample)), since the
    Welch bins are multiples of fs / nperseg = oversample * dv.  So the PSD is
    evaluated once on that grid (:attr:`grid_hz`) and each bin's expectation is
    a dot product with the kernel: an hour's analysis evaluated its model
    1.2 million times (twice: x and theta) for 3,000 bins; on the grid it is
    36,000 points, once, for both.

    >>> import numpy as np
    >>> kern = WelchKernel(fs=64.0, nperseg=256, f_max_hz=12.0)
    >>> flat = np.full((1, kern.grid_hz.size), 2.0)
    >>> bool(np.allclose(kern.expected(flat, [1.0, 10.0]), 2.0, rtol=1e-3))
    True
    """

    def __init__(self, fs: float, nperseg: int, f_max_hz: float, window: str = "hann", half_width_bins: int = 12,
                 oversample: int = 16):
        w = scipy.signal.get_window(window, nperseg)
        n_fft = nperseg * oversample
        kernel = np.abs(np.fft.fft(w, n_fft)) ** 2 / (fs * np.sum(w**2))
        self.dv = fs / n_fft
        self.m = np.arange(-half_width_bins * oversample, half_width_bins * oversample + 1)
        k = kernel[self.m % n_fft] * self.dv
        self.k = k / k.sum()
        j_max = int(np.ceil(f_max_hz / self.dv)) + self.m[-1] + 1
        self.grid_hz = np.arange(j_max + 1) * self.dv
        self.grid_hz[0] = self.dv  # as expected_welch_psd: |f - v| floored at dv (a one-sided PSD folds back)

    def expected(self, psd_on_grid, f_hz) -> np.ndarray:
        """E[Welch PSD] at ``f_hz`` (bins of the Welch grid) from ``psd_on_grid`` (rows, grid): (rows, len(f_hz))."""
        psd_on_grid = np.atleast_2d(psd_on_grid)
        j = np.rint(np.asarray(f_hz, float) / self.dv).astype(np.int64)
        if np.any(j + self.m[-1] >= self.grid_hz.size):
            raise ValueError(f"f_hz up to {float(np.max(f_hz)):g} Hz: beyond the kernel's grid "
                             f"({self.grid_hz[-1] - self.m[-1] * self.dv:g} Hz)")
        at = np.abs(j[:, None] - self.m[None, :])  # |f - v| / dv
        return psd_on_grid[:, at] @ self.k

