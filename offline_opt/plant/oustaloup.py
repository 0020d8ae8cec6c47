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

Beyond the band the loop can act on, the weight is rolled off (``rolloff_hz``,
an n-th order Butterworth low-pass B(s)): W(f) = (f / f_norm)^-alpha |B(f)|.
Without it the weighted open-loop motion above a sampled loop's reach, which no
controller changes, dominated the H2 cost (docs/optimiser.md, "The cost").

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

from offline_opt.models.instruments import butterworth_poles
from offline_opt.statespace import StateSpace, zpk_to_ss


class OustaloupWeight:
    """W(s) ~ (s / (2 pi f_norm))^-alpha on ``band_hz``."""

    def __init__(self, alpha: float, band_hz: tuple[float, float], sections_per_decade: float = 1.5,
                 widen_decades: float = 1.0, f_norm_hz: float = 1.0, rolloff_hz: float = 0.0,
                 rolloff_order: int = 0):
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
        self.rolloff_hz, self.rolloff_order = float(rolloff_hz), int(rolloff_order)
        self.rolloff_poles = butterworth_poles(self.rolloff_order, 2 * np.pi * self.rolloff_hz) if self.rolloff_order else np.zeros(0)
        gain = wh**gamma
        s0 = 2j * np.pi * f_norm_hz
        raw = gain * np.prod(s0 - self.zeros) / np.prod(s0 - self.poles)
        self.gain = float(gain / abs(raw))
        #: the roll-off's unit DC gain (prod |p|), folded into the zpk gain
        self.rolloff_gain = float(np.real(np.prod(-self.rolloff_poles))) if self.rolloff_order else 1.0

    @property
    def all_poles(self) -> np.ndarray:
        """The Oustaloup sections' poles and the roll-off's."""
        return np.concatenate([self.poles, self.rolloff_poles])

    @property
    def total_gain(self) -> float:
        """The zpk gain of the whole weight (the roll-off's unit DC gain included)."""
        return self.gain * self.rolloff_gain

    @property
    def order(self) -> int:
        return len(self.poles) + len(self.rolloff_poles)

    def rolloff(self, f_hz) -> np.ndarray:
        """B(j 2 pi f), the Butterworth roll-off (1 without one)."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        if not self.rolloff_order:
            return np.ones(s.shape, complex)
        return self.rolloff_gain / np.prod(s[..., None] - self.rolloff_poles, axis=-1)

    def response(self, f_hz) -> np.ndarray:
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        sections = self.gain * np.prod(s[..., None] - self.zeros, axis=-1) / np.prod(s[..., None] - self.poles, axis=-1)
        return sections * self.rolloff(f_hz)

    def ideal(self, f_hz) -> np.ndarray:
        """(f / f_norm)^-alpha |B(f)|: what the sections approximate, times the roll-off."""
        return (np.asarray(f_hz, dtype=float) / self.f_norm_hz) ** -self.alpha * np.abs(self.rolloff(f_hz))

    def worst_db(self, f_hz) -> float:
        """Worst magnitude error against (f/f_norm)^-alpha, dB."""
        return float(np.max(np.abs(20 * np.log10(np.abs(self.response(f_hz)) / self.ideal(f_hz)))))

    def ss(self) -> StateSpace:
        return zpk_to_ss(self.zeros, self.all_poles, self.total_gain)
