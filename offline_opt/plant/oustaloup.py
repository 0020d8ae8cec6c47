"""Oustaloup's recursive approximation of the fractional weight f^-alpha.

To weight every decade equally in the H2 norm of z2 the paper multiplies the
x weight by f^-alpha (alpha = 0.5).  Oustaloup et al. (2000, IEEE TCAS-I 47,
25-39) approximate s^gamma (here gamma = -alpha) on [w_b, w_h] by 2N+1
first-order sections with geometrically spaced zeros and poles::

    s^gamma ~ K prod_{k=-N..N} (s + w'_k) / (s + w_k)
    w'_k = w_b (w_h/w_b)^((k + N + (1 - gamma)/2) / (2N + 1))
    w_k  = w_b (w_h/w_b)^((k + N + (1 + gamma)/2) / (2N + 1)),   K = w_h^gamma

The approximation is built on a band one decade wider than the design band
on each side (the recursion is least accurate at its own edges) and is
normalised to 1 at ``f_norm_hz``, so that W(f) = (f / f_norm)^-alpha.

Examples
--------
>>> import numpy as np
>>> w = OustaloupWeight(alpha=0.5, band_hz=(1e-2, 1e2))
>>> f = np.logspace(-2, 2, 81)
>>> bool(w.worst_db(f) < 0.1)
True
"""
from __future__ import annotations

import numpy as np

from offline_opt.statespace import StateSpace, zpk_to_ss


class OustaloupWeight:
    """W(s) ~ (s / (2 pi f_norm))^-alpha on ``band_hz``."""

    def __init__(self, alpha: float, band_hz: tuple[float, float], sections_per_decade: float = 1.5,
                 widen_decades: float = 1.0, f_norm_hz: float = 1.0):
        if not 0 < alpha < 1:
            raise ValueError(f"alpha must be in (0, 1), got {alpha}")
        self.alpha = alpha
        self.band_hz = band_hz
        self.f_norm_hz = f_norm_hz
        wb = 2 * np.pi * band_hz[0] / 10**widen_decades
        wh = 2 * np.pi * band_hz[1] * 10**widen_decades
        decades = np.log10(wh / wb)
        N = max(int(np.ceil((sections_per_decade * decades - 1) / 2)), 1)
        gamma = -alpha
        k = np.arange(-N, N + 1)
        self.zeros = -wb * (wh / wb) ** ((k + N + (1 - gamma) / 2) / (2 * N + 1))
        self.poles = -wb * (wh / wb) ** ((k + N + (1 + gamma) / 2) / (2 * N + 1))
        gain = wh**gamma
        s0 = 2j * np.pi * f_norm_hz
        raw = gain * np.prod(s0 - self.zeros) / np.prod(s0 - self.poles)
        self.gain = float(gain / abs(raw))

    @property
    def order(self) -> int:
        return len(self.poles)

    def response(self, f_hz) -> np.ndarray:
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        return self.gain * np.prod(s[..., None] - self.zeros, axis=-1) / np.prod(s[..., None] - self.poles, axis=-1)

    def ideal(self, f_hz) -> np.ndarray:
        return (np.asarray(f_hz, dtype=float) / self.f_norm_hz) ** -self.alpha

    def worst_db(self, f_hz) -> float:
        """Worst magnitude error against (f/f_norm)^-alpha, dB."""
        return float(np.max(np.abs(20 * np.log10(np.abs(self.response(f_hz)) / self.ideal(f_hz)))))

    def ss(self) -> StateSpace:
        return zpk_to_ss(self.zeros, self.poles, self.gain)
