"""Welch's method one sample block at a time: memory set by the segment length, not the record's.

Hann window, 50 % overlap, linear detrend per segment, one-sided PSD in
unit^2/Hz (the same estimate as ``scipy.signal.welch(..., detrend="linear")``
on the samples fed so far, up to the segments that fit); prewhitened, bin by bin the smaller of that and
the same without the detrend (the class's docstring says why).

Examples
--------
>>> import numpy as np, scipy.signal
>>> x = np.random.default_rng(0).standard_normal(10000)
>>> w = StreamingWelch(fs=100.0, nperseg=256)
>>> for chunk in np.array_split(x, 37):
...     w.feed(chunk)
>>> f, p = w.result()
>>> f2, p2 = scipy.signal.welch(x, fs=100.0, nperseg=256, detrend="linear")
>>> bool(np.allclose(p, p2))
True
"""
from __future__ import annotations

import numpy as np
import scipy.signal


class StreamingWelch:
    """``prewhiten = d``: the estimate is made on the d-th difference of the samples and divided by
    |2 sin(pi f / fs)|^(2 d) after, so that a red spectrum (platform motion: most of its power below
    0.1 Hz) does not leak through the window's sidelobes into the high frequencies.

    Prewhitened, each bin is the smaller of two estimates of the same segments that differ only in the line
    taken out of each: a least-squares one, and none.  Each fails at the lowest bins, and only upwards (what
    leaks in adds power), each from its own side.  The line keeps a drift below the first bin out of them
    (without it, a BRS-T360 platform's drift below 10 mHz put 13x the model into x's 0.016-0.1 Hz and raised
    its 0.1-0.5 Hz by 19 %).  But a line fitted through a series that the difference has made blue
    carries the high band into the lowest bins, falling only as 1/k^2 with the distance k in bins, and the
    division by the difference's gain (7.7e14 at 0.031 Hz of a 1024 Hz record for d = 2) raises it: it put
    theta at 16x the model over 0.016-0.1 Hz (1.6e-9 rad/sqrt(Hz) at 0.031 Hz of a record whose whole RMS
    was 2.0e-11).  Without the line the estimate is the window's kernel on the differences' spectrum
    exactly, as etiso analyze's prediction sees it.  Both come from one FFT: the undetrended segment's
    transform is the detrended one's plus the line's.
    """

    def __init__(self, fs: float, nperseg: int, prewhiten: int = 0):
        self.fs, self.nperseg, self.step = float(fs), int(nperseg), int(nperseg) // 2
        self.window = scipy.signal.get_window("hann", self.nperseg)
        t = np.arange(self.nperseg) - (self.nperseg - 1) / 2.0
        self._line = np.stack([self.window, t * self.window / float(t @ t)])  # the window times 1 and times t
        self._line_fft = np.fft.rfft(self._line, axis=1)  # what the line adds back to a detrended segment's FFT
        self.sum_undetrended = np.zeros(self.nperseg // 2 + 1)
        self.scale = 1.0 / (self.fs * np.sum(self.window**2))
        self.buffer = np.zeros(0)
        self.sum = np.zeros(self.nperseg // 2 + 1)
        self.averages = 0
        self.samples = 0
        self.pending: list = []  # small pieces, joined once a half segment is in (one sample per message is common)
        self.pending_n = 0
        self.prewhiten = int(prewhiten)
        self.first_sample = 0  #: the record's sample that the first segment starts at (the caller's bookkeeping)
        self._tail = np.zeros(0)  # the last samples, to difference across chunks

    def feed(self, x) -> None:
        x = np.asarray(x, float)
        self.samples += x.size
        if self.prewhiten:
            joined = np.concatenate([self._tail, x])
            self._tail = joined[-self.prewhiten:]
            x = np.diff(joined, n=self.prewhiten) if joined.size > self.prewhiten else np.zeros(0)
            if joined.size <= self.prewhiten:
                self._tail = joined
        self.pending.append(x)
        self.pending_n += x.size
        if self.pending_n >= self.step:
            self._process()

    def _process(self) -> None:
        x = np.concatenate(self.pending) if self.pending else np.zeros(0)
        self.pending, self.pending_n = [], 0
        buf = np.concatenate([self.buffer, x])
        n_seg = (buf.size - self.nperseg) // self.step + 1 if buf.size >= self.nperseg else 0
        if n_seg > 0:
            segs = np.lib.stride_tricks.sliding_window_view(buf, self.nperseg)[::self.step][:n_seg]  # a view
            windowed, coef = _detrended_windowed(segs, self.window, self._line, with_coefficients=True)
            spec = np.fft.rfft(windowed, axis=1)
            self.sum += (spec.real**2 + spec.imag**2).sum(axis=0)
            if self.prewhiten:
                spec += coef @ self._line_fft
                self.sum_undetrended += (spec.real**2 + spec.imag**2).sum(axis=0)
            self.averages += n_seg
            buf = buf[n_seg * self.step:]
        self.buffer = buf

    def remove(self, first: "StreamingWelch") -> float:
        """Take out the segments of ``first``: an estimate fed the same samples that this one was fed first,
        as far as its own segments reach (a discard that is known only after the pass).  Returns r, the
        largest bin's power taken out over the power left: the sums left carry a rounding error of about r
        times the float epsilon, relative (a start-up 1e5 times the settled power in 3 of 200 segments: r of
        about 1.5e3, an error of 3e-13).

        >>> import numpy as np
        >>> x = np.random.default_rng(1).standard_normal(5000)
        >>> whole, head, rest = StreamingWelch(100.0, 256), StreamingWelch(100.0, 256), StreamingWelch(100.0, 256)
        >>> whole.feed(x); head.feed(x[:3 * 128 + 128]); rest.feed(x[3 * 128:])
        >>> r = whole.remove(head)
        >>> (whole.averages, rest.averages, bool(np.allclose(whole.result()[1], rest.result()[1], rtol=1e-12)))
        (35, 35, True)
        """
        for w in (self, first):
            if w.pending:
                w._process()
        if first.nperseg != self.nperseg or first.prewhiten != self.prewhiten or first.averages > self.averages:
            raise ValueError("remove: the segments taken out must be this estimate's own first segments")
        self.sum -= first.sum
        self.sum_undetrended -= first.sum_undetrended
        self.averages -= first.averages
        self.samples -= first.averages * self.step
        if self.averages == 0:  # nothing left: exact zeros, not the rounding of a difference
            self.sum[:] = 0.0
            self.sum_undetrended[:] = 0.0
            return 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = [first.sum / self.sum] + ([first.sum_undetrended / self.sum_undetrended] if self.prewhiten else [])
        return float(max(np.nanmax(r, initial=0.0) for r in ratio))

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(f in Hz, one-sided PSD); raises if no whole segment was fed."""
        if self.pending:
            self._process()
        if self.averages == 0:
            raise ValueError(f"{self.samples} samples: fewer than one segment of {self.nperseg}")
        p = (np.minimum(self.sum, self.sum_undetrended) if self.prewhiten else self.sum) / self.averages * self.scale
        p[1:-1 if self.nperseg % 2 == 0 else None] *= 2.0
        f = np.fft.rfftfreq(self.nperseg, 1.0 / self.fs)
        if self.prewhiten:
            gain = difference_gain(f, self.fs, self.prewhiten)
            with np.errstate(divide="ignore", invalid="ignore"):
                p = np.where(gain > 0, p / gain, 0.0)
        return f, p


def _detrended_windowed(segs: np.ndarray, window: np.ndarray, line: np.ndarray, with_coefficients: bool = False):
    """Each row less its least-squares line (scipy.signal.detrend(type="linear")), times the window.

    On a centred time axis t the line's two coefficients are independent, the mean and sum(t x) / sum(t^2).
    The window times the line is then the product of those coefficients with ``line`` (the window and
    t window / sum(t^2)): one new array besides the result, where subtracting the line first made four (the
    Welch step was half of a long record's analysis).

    >>> import numpy as np, scipy.signal
    >>> x = np.random.default_rng(0).standard_normal((3, 64))
    >>> w = scipy.signal.get_window("hann", 64)
    >>> t = np.arange(64) - 31.5
    >>> ours = _detrended_windowed(x, w, np.stack([w, t * w / (t @ t)]))
    >>> bool(np.allclose(ours, scipy.signal.detrend(x, axis=1) * w, rtol=0, atol=1e-14))
    True
    """
    n = segs.shape[1]
    t = np.arange(n) - (n - 1) / 2.0
    coef = np.stack([segs.mean(axis=1), segs @ t], axis=1)
    out = segs * window
    out -= coef @ line
    return (out, coef) if with_coefficients else out


def difference_gain(f, fs: float, order: int) -> np.ndarray:
    """|1 - e^{-j w T}|^(2 order): the power gain of the order-th difference."""
    return (2 * np.sin(np.pi * np.asarray(f, float) / fs)) ** (2 * order)
