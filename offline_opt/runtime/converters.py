"""The converters and the instruments' responses, one sample at a time: what a rig puts between platform and filters.

* :class:`Adc`: a sensor channel's AA filter, its range (a reading beyond it is clipped and counted) and
  its quantisation to ``quantum`` (volts).
* Each converter's own noise is a seeded triangular (TPDF) dither of +-1 step added before the rounding.
  Without it the rounding of a signal that moves by less than a step per sample is a staircase that follows
  the signal, not noise: on the graph it pushed the platform's x 2-4 dB above a white-rounding model at
  5-30 Hz.  With it the error is white and independent of the signal, of variance q^2/4 (Lipshitz,
  Wannamaker and Vanderkooy, J. Audio Eng. Soc. 40, 355 (1992)); a real converter's analogue noise does the
  same.
* :class:`Dac`: a command's drive (SI to volts), range, quantisation, AI filter and back to SI through the
  actuator's gain; the platform holds it over the sample (the plant's zero-order hold).
* :class:`SensorChain`: an instrument's channels, each through its response (second-order sections at the
  node's rate) and its ADC: SI in, volts out.

Numpy-free on the hot path (plain floats, :class:`~offline_opt.runtime.sos.SosFilter`).  The sections and
quanta come from :mod:`offline_opt.models.emulation`, which reads them from a configuration's ``chain:``.

Examples
--------
>>> adc = Adc(None, quantum=0.5, range_v=2.0, seed=1)
>>> all(abs(adc.convert(v) - v) <= 1.0 for v in (0.3, 0.8)), adc.convert(5.0), adc.clipped
(True, 2.0, 1)
"""
from __future__ import annotations

import math

import numpy as np

from .sos import SosFilter

_BLOCK = 4096  #: dither values drawn at a time


class Dither:
    """Seeded TPDF dither of +-1 step (the sum of two uniform draws, minus one), drawn in blocks."""

    def __init__(self, seed):
        self._rng = np.random.default_rng(seed)
        self._values: list = []

    def next(self) -> float:
        if not self._values:
            u = self._rng.random((_BLOCK, 2))
            self._values = (u[:, 0] + u[:, 1] - 1.0).tolist()[::-1]
        return self._values.pop()


def _quantise(v: float, q: float, dither: Dither | None) -> float:
    if q <= 0:
        return v
    d = dither.next() * q if dither is not None else 0.0
    return math.floor((v + d) / q + 0.5) * q


class Adc:
    """AA filter (sections or None), clip at +-range_v (counted), round to ``quantum`` (0: none) with the
    dither of ``seed`` (None: no dither, a bare rounding)."""

    def __init__(self, aa_sos, quantum: float, range_v: float, seed=None):
        self.aa = SosFilter(aa_sos) if aa_sos is not None else None
        self.quantum = float(quantum)
        self.range_v = float(range_v)
        self.dither = Dither(seed) if seed is not None else None
        self.clipped = 0

    def convert(self, v: float) -> float:
        if self.aa is not None:
            v = self.aa.step(v)
        if v > self.range_v or v < -self.range_v:
            self.clipped += 1
            v = self.range_v if v > 0 else -self.range_v
        return _quantise(v, self.quantum, self.dither)


class Dac:
    """SI command -> volts (/ unit_per_v), clip (counted), round to ``quantum`` (dithered as the ADC's),
    AI filter, -> SI."""

    def __init__(self, quantum: float, range_v: float, unit_per_v: float, ai_sos=None, seed=None):
        self.quantum, self.range_v, self.unit_per_v = float(quantum), float(range_v), float(unit_per_v)
        self.ai = SosFilter(ai_sos) if ai_sos is not None else None
        self.dither = Dither(seed) if seed is not None else None
        self.clipped = 0

    def convert(self, command: float) -> float:
        v = command / self.unit_per_v
        if v > self.range_v or v < -self.range_v:
            self.clipped += 1
            v = self.range_v if v > 0 else -self.range_v
        v = _quantise(v, self.quantum, self.dither)
        if self.ai is not None:
            v = self.ai.step(v)
        return v * self.unit_per_v


class SensorChain:
    """An instrument's channels: each SI value through its response's sections, then its ADC (or none)."""

    def __init__(self, responses, adcs, units):
        self.responses = [SosFilter(s) for s in responses]
        self.adcs = list(adcs)
        self.units = tuple(units)

    @property
    def clipped(self) -> int:
        return sum(a.clipped for a in self.adcs if a is not None)

    def convert(self, values) -> tuple:
        out = []
        for v, response, adc in zip(values, self.responses, self.adcs):
            v = response.step(v)
            out.append(adc.convert(v) if adc is not None else v)
        return tuple(out)
