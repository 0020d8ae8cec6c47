"""A seeded excitation added to the platform's actuators or to a sensor's output: band-limited white or a swept sine.

This is the rig's identification signal (a front end's excitation point): ``etiso sim --excite CHANNEL``
adds it to force_x (N) or torque_y (N m) where the plant is driven, or to a sensor's output
(:data:`SENSOR_CHANNELS`, e.g. omnisens_x in m) before the controller reads it, and records it on its own
topic, so ``etiso identify`` can compute the responses from it.

* ``white``: Gaussian noise with a flat one-sided ASD of ``amplitude / sqrt(f_hi - f_lo)`` over the band
  ``[f_lo, f_hi]`` (the channel's own ``amplitude`` where one is given a channel) and nothing outside it
  (:class:`~offline_opt.runtime.colored_noise.ColoredNoise`), so its RMS is ``amplitude``.  Each channel has its own stream, seeded by (seed, channel): two excited channels
  are uncorrelated, and the same seed gives the same excitation.
* ``sweep``: a logarithmic chirp from f_lo to f_hi, repeated every ``period_s`` (a whole number of
  samples), of RMS ``amplitude`` (peak ``amplitude * sqrt(2)``).  Periodic, so ``etiso identify`` reads
  it without leakage (rectangular windows of one period), which a random excitation cannot give at the
  ISI's Q-100 modes.  One channel a run: two sweeps of one period are one signal to the estimator, so
  the second channel is excited in a second run.

Examples
--------
>>> spec = ExcitationSpec(channels=("force_x",), kind="sweep", amplitude=1.0, band_hz=(1.0, 10.0), period_s=4.0)
>>> gen = Excitation(spec, fs=256.0, seed=0)
>>> x = np.array([gen.next()[0] for _ in range(1024)])
>>> bool(abs(np.sqrt(np.mean(x**2)) - 1.0) < 0.02)
True
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from offline_opt.errors import ConfigError

from .colored_noise import ColoredNoise, stream_seed

#: The channels an excitation can drive, with their SI unit: the platform's actuators, in its inputs' order.
ACTUATOR_CHANNELS = {"force_x": "N", "torque_y": "N m"}
#: The sensor outputs an excitation can be added to (``<instrument>_<channel>``, the instrument's SI unit): the
#: point where a front end injects to measure a loop's response; a configuration carries some of them.
SENSOR_CHANNELS = {"hoqi_x": "m", "hoqi_theta": "rad", "omnisens_x": "m", "omnisens_theta": "rad", "t360_x": "m",
                   "brs_theta": "rad"}
CHANNEL_UNITS = {**ACTUATOR_CHANNELS, **SENSOR_CHANNELS}
KINDS = ("white", "sweep")


def sensor_channel(name: str) -> tuple[str, str]:
    """("hoqi", "theta") of "hoqi_theta": the instrument and its output channel.

    >>> sensor_channel("omnisens_x")
    ('omnisens', 'x')
    """
    kind, _, channel = name.rpartition("_")
    return kind, channel


@dataclasses.dataclass(frozen=True, kw_only=True)
class ExcitationSpec:
    """What is injected: which channels, which signal, how large (RMS, SI) and over which band (Hz)."""

    channels: tuple[str, ...]
    kind: str = "white"
    #: RMS of each channel's signal, in the channel's unit: one for all, or one a channel (an actuator's N and a
    #: sensor's m differ by ten decades)
    amplitude: float | tuple[float, ...] = 1.0
    band_hz: tuple[float, float] = (0.05, 200.0)
    period_s: float = 32.0  #: sweep: one chirp from f_lo to f_hi takes this long (32 s: 10 averages in 600 s)

    def validate(self, fs: float, where: str = "--excite", sensors: tuple[str, ...] | None = None) -> None:
        """Refuse what cannot be generated, naming the option and the reason.  ``sensors``: the instruments
        that the run carries (a sensor channel of another is refused); None: any."""
        if not self.channels:
            raise ConfigError(f"{where}: no channel given")
        unknown = [c for c in self.channels if c not in CHANNEL_UNITS]
        if unknown:
            raise ConfigError(f"{where}: {', '.join(unknown)}: not an excitable channel "
                              f"(expected {', '.join(CHANNEL_UNITS)})")
        absent = [c for c in self.sensor_channels() if sensors is not None and sensor_channel(c)[0] not in sensors]
        if absent:
            raise ConfigError(f"{where}: {', '.join(absent)}: this run has no such sensor (its sensors: "
                              f"{', '.join(sensors)})")
        if len(set(self.channels)) != len(self.channels):
            raise ConfigError(f"{where}: a channel is given twice ({', '.join(self.channels)})")
        if self.kind not in KINDS:
            raise ConfigError(f"{where}-kind: expected {' or '.join(KINDS)}, got {self.kind!r}")
        if isinstance(self.amplitude, tuple) and len(self.amplitude) != len(self.channels):
            raise ConfigError(f"{where}-amplitude: one RMS for all channels or one a channel ({len(self.channels)}), "
                              f"got {len(self.amplitude)}")
        if not all(math.isfinite(a) and a > 0 for a in self.amplitudes()):
            raise ConfigError(f"{where}-amplitude: must be a finite RMS > 0, got {self.amplitude}")
        lo, hi = self.band_hz
        if not (0 < lo < hi <= fs / 2):
            raise ConfigError(f"{where}-band: expected 0 < f_lo < f_hi <= fs/2 = {fs / 2:g} Hz, got {lo:g} {hi:g}")
        if self.kind == "sweep":
            if len(self.channels) != 1:
                raise ConfigError(f"{where}-kind sweep: one channel a run (got {', '.join(self.channels)}): two "
                                  "periodic sweeps cannot be told apart; excite the other channel in another run")
            period = self.period_s * fs
            if not (self.period_s > 0 and abs(period - round(period)) < 1e-6 and round(period) >= 16):
                raise ConfigError(f"{where}-period: must be a whole number of samples, at least 16, at fs = "
                                  f"{fs:g} Hz, got {self.period_s} s")

    def amplitudes(self) -> tuple[float, ...]:
        """Each channel's RMS."""
        if isinstance(self.amplitude, tuple):
            return tuple(float(a) for a in self.amplitude)
        return (float(self.amplitude),) * len(self.channels)

    def units(self) -> tuple[str, ...]:
        return tuple(CHANNEL_UNITS[c] for c in self.channels)

    def actuator_channels(self) -> tuple[str, ...]:
        return tuple(c for c in self.channels if c in ACTUATOR_CHANNELS)

    def sensor_channels(self) -> tuple[str, ...]:
        return tuple(c for c in self.channels if c in SENSOR_CHANNELS)

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self))

    @classmethod
    def from_json(cls, text: str) -> "ExcitationSpec | None":
        """The spec a node parameter or a bag's metadata carries ('' for none)."""
        if not text:
            return None
        d = json.loads(text)
        a = d["amplitude"]
        return cls(channels=tuple(d["channels"]), kind=d["kind"],
                   amplitude=tuple(float(v) for v in a) if isinstance(a, list) else float(a),
                   band_hz=(float(d["band_hz"][0]), float(d["band_hz"][1])), period_s=float(d["period_s"]))


class Excitation:
    """The excitation's samples, one tuple (a value per channel) per call of :meth:`next`.

    ``channels``: only these of the spec's (default all), each the same stream as in the whole: a sensor node
    adds its own channels' values, the plant those of the actuators, and both are the values on /excitation.
    """

    def __init__(self, spec: ExcitationSpec, fs: float, seed: int, taps: int = 2**18,
                 channels: tuple[str, ...] | None = None):
        spec.validate(fs)
        self.spec, self.fs = spec, float(fs)
        self.channels = tuple(spec.channels if channels is None else channels)
        if not set(self.channels) <= set(spec.channels):
            raise ValueError(f"channels {self.channels} are not all of the spec's {spec.channels}")
        self.k = 0
        lo, hi = spec.band_hz
        rms = dict(zip(spec.channels, spec.amplitudes()))
        if spec.kind == "white":
            def band(level):
                return lambda f: np.where((f >= lo) & (f <= hi), level, 0.0)

            self._streams = [ColoredNoise(band(rms[c] / math.sqrt(hi - lo)), fs, stream_seed(seed, f"excitation.{c}"),
                                          taps) for c in self.channels]
        else:
            self._streams = None
            # log chirp f(t) = lo (hi/lo)^(t/T): phase 2 pi lo T (r^(t/T) - 1) / ln r
            self._rate = math.log(hi / lo)
            self._sweep_rms = rms[spec.channels[0]]

    def period_samples(self) -> int:
        return int(round(self.spec.period_s * self.fs))

    def _sweep(self, k: int) -> float:
        T = self.spec.period_s
        t = (k % self.period_samples()) / self.fs
        lo, hi = self.spec.band_hz
        phase = 2 * math.pi * lo * T * (math.exp(self._rate * t / T) - 1.0) / self._rate
        return self._sweep_rms * math.sqrt(2.0) * math.sin(phase)

    def next(self) -> tuple[float, ...]:
        k = self.k
        self.k += 1
        if self._streams is not None:
            return tuple(s.next() for s in self._streams)
        return (self._sweep(k),) if self.channels else ()

    def skip_to(self, k: int) -> None:
        """Go on from sample ``k`` (a node that starts late: its streams are sequential)."""
        while self.k < k:
            self.next()
