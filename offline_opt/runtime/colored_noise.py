"""Seeded, streaming Gaussian noise with a prescribed one-sided amplitude spectral density.

White noise of unit variance is filtered by a linear-phase FIR whose
magnitude is ``asd(f) * sqrt(fs / 2)`` (white noise of variance 1 sampled at
fs has a one-sided PSD of 2 / fs), by FFT overlap-save, so memory stays
constant however long the stream runs.  The FIR is the inverse FFT of the
target magnitude, centred and Hann-windowed; its length sets the frequency
resolution, ~ 2 fs / taps (8 mHz at 1024 Hz with the default 2^18 taps: the model is
followed to 0.2 dB above 0.05 Hz).

Examples
--------
>>> import numpy as np
>>> gen = ColoredNoise(lambda f: np.full_like(f, 1.0e-9), fs=256.0, seed=1, taps=2**12)
>>> x = gen.take(2**15)
>>> bool(abs(np.std(x) / (1.0e-9 * np.sqrt(128.0)) - 1.0) < 0.05)
True
"""
from __future__ import annotations

import numpy as np


class ColoredNoise:
    """Gaussian noise with ASD ``asd(f)`` (unit/sqrt(Hz)), produced block by block."""

    def __init__(self, asd, fs: float, seed, taps: int = 2**18, f_min_hz: float = 1.0e-3):
        if not fs > 0:
            raise ValueError(f"fs must be > 0, got {fs}")
        if taps < 16 or taps & (taps - 1):
            raise ValueError(f"taps must be a power of two >= 16, got {taps}")
        self.fs = float(fs)
        self.taps = taps
        f = np.fft.rfftfreq(taps, 1.0 / fs)
        target = np.zeros(f.size)
        target[1:] = np.asarray(asd(np.maximum(f[1:], f_min_hz)), float) * np.sqrt(fs / 2.0)
        if not np.all(np.isfinite(target)) or np.any(target < 0):
            raise ValueError("the ASD must be finite and non-negative on (0, fs/2]")
        h = np.roll(np.fft.irfft(target, taps), taps // 2) * np.hanning(taps)
        self.n_fft = 2 * taps
        self._H = np.fft.rfft(h, self.n_fft)
        self._rng = np.random.default_rng(seed)
        self._history = self._rng.standard_normal(taps - 1)
        # The first block now, not at the first sample: a graph holds a dozen streams, and their first blocks
        # (an FFT of 2 taps points each) took 128 ms at sample 0 of a realtime run: 35 deadlines missed at 256 Hz.
        self._refill()

    def _refill(self) -> None:
        new = self._rng.standard_normal(self.n_fft - (self.taps - 1))
        x = np.concatenate([self._history, new])
        y = np.fft.irfft(np.fft.rfft(x) * self._H, self.n_fft)
        self._block = y[self.taps - 1:]
        self._history = x[-(self.taps - 1):]
        self._pos = 0

    def take(self, n: int) -> np.ndarray:
        """The next ``n`` samples of the stream."""
        out = np.empty(n)
        filled = 0
        while filled < n:
            if self._pos >= self._block.size:
                self._refill()
            k = min(n - filled, self._block.size - self._pos)
            out[filled:filled + k] = self._block[self._pos:self._pos + k]
            self._pos += k
            filled += k
        return out

    def next(self) -> float:
        """One sample (cheap: a block is computed every ``taps`` samples, the first one at construction)."""
        if self._pos >= self._block.size:
            self._refill()
        v = self._block[self._pos]
        self._pos += 1
        return float(v)


def stream_seed(seed: int, stream: str) -> list[int]:
    """A seed for one named stream of a run: the same (seed, name) always gives the same noise."""
    return [int(seed), *stream.encode()]
