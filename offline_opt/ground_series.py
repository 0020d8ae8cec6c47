"""Ground-motion time series for playback: the model, a MiniSEED record, or a recorded bag.

Every source yields (x_g in m, theta_g in rad) one sample at a time at fs.
The MiniSEED source removes the instrument response with obspy (to
displacement), resamples to fs and repeats when it runs out; it carries no
tilt, so theta_g comes from the model.

Examples
--------
>>> from offline_opt.configuration import load_configuration
>>> src = ground_source(load_configuration("omnisens"), fs=64.0, seed=0, source="model", taps=2**10)
>>> len(src.next())
2
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .config import ConfigError
from .sensor_emulation import ground_generators


class ModelGround:
    def __init__(self, cfg, fs: float, seed: int, taps: int = 2**18):
        self.gx, self.gt = ground_generators(cfg, fs, seed, taps)

    def next(self) -> tuple[float, float]:
        return self.gx.next(), self.gt.next()


class ArrayGround:
    """A recorded x_g series (and optionally theta_g); the model fills in a missing theta."""

    def __init__(self, x: np.ndarray, theta=None, theta_source=None):
        if x.size == 0:
            raise ConfigError("the ground record holds no samples")
        self.x, self.theta, self.theta_source = x, theta, theta_source
        self.i = 0

    def next(self) -> tuple[float, float]:
        i = self.i % self.x.size
        self.i += 1
        th = self.theta[i] if self.theta is not None else self.theta_source.next()
        return float(self.x[i]), float(th)


MAX_RECORD_S = 7200.0  #: at most this much of the record is used (a day at 1024 Hz would be 700 MB)


def miniseed_displacement(path, response: str, fs: float, max_s: float = MAX_RECORD_S) -> np.ndarray:
    """Displacement (m) at fs from the first trace of a MiniSEED file, response removed (its first max_s s)."""
    import obspy

    try:
        st = obspy.read(str(path))
    except Exception as exc:
        raise ConfigError(f"{path}: not a readable MiniSEED file ({exc})") from None
    if len(st) == 0:
        raise ConfigError(f"{path}: no trace in the file")
    tr = st.merge(fill_value="interpolate")[0]
    tr.trim(tr.stats.starttime, tr.stats.starttime + max_s)
    if response:
        try:
            inv = obspy.read_inventory(str(response))
        except Exception as exc:
            raise ConfigError(f"{response}: not a readable response file ({exc})") from None
        tr.remove_response(inventory=inv, output="DISP", pre_filt=[0.002, 0.004, 0.45 * tr.stats.sampling_rate,
                                                                     0.5 * tr.stats.sampling_rate])
    tr.detrend("linear")
    if tr.stats.sampling_rate != fs:
        tr.resample(fs) if fs > tr.stats.sampling_rate else tr.resample(fs, no_filter=False)
    return np.asarray(tr.data, float)


def bag_ground(path) -> tuple[np.ndarray, np.ndarray]:
    """x_g and theta_g recorded on /ground/motion in a bag."""
    from .bag_io import read_channels

    ch = read_channels(path, "/ground/motion")
    return ch["x"], ch["theta"]


def ground_source(cfg, fs: float, seed: int, source: str = "model", path: str = "", response: str = "",
                  taps: int = 2**18):
    if source == "model":
        return ModelGround(cfg, fs, seed, taps)
    if not path:
        raise ConfigError(f"source {source!r}: the parameter 'path' is empty")
    if not Path(path).exists():
        raise ConfigError(f"{path}: no such file (ground source {source!r})")
    if source == "miniseed":
        return ArrayGround(miniseed_displacement(path, response, fs), theta_source=ModelGround(cfg, fs, seed, taps).gt)
    if source == "bag":
        x, th = bag_ground(path)
        return ArrayGround(x, th)
    raise ConfigError(f"source: expected model, miniseed or bag, got {source!r}")
