"""Ground translation and tilt: a measured site spectrum, a user's percentile ASD, or a parametric model.

The configuration's ``ground`` section names one of three sources of x_g, the horizontal ground
displacement ASD in m/sqrt(Hz):

* ``site: sos_enattos`` or ``site: terziet``: the Einstein Telescope candidate sites' Rayleigh-wave
  spectra and phase speeds (public ET-NoiseBudget files; ``offline_opt/configs/sites/*.yaml`` hold them
  with their sources).  The files are PSDs in m^2/Hz: the ASD is their square root;
* ``asd_file: PATH``: the JSON that ``etiso ground-asd`` writes (a percentile of a user's MiniSEED
  record), with the Rayleigh phase speeds given in the section;
* ``parametric: {...}``: a sum in power of three terms, the high-noise stress case::

      x_g(f)^2 = (A_lf (f_lf / f)^p_lf)^2                       low-frequency rise
               + (A_ms exp(-ln(f / f_ms)^2 / (2 sigma^2)))^2      secondary microseism
               + (2 A_hf / ((f / f_hf)^p_hf + (f_hf / f)^2))^2    cultural hump at f_hf and its tail

A table is interpolated linearly in log-log.  Outside it (the design band reaches 10 mHz, the site files
start at 0.1 Hz), below its first point the ASD keeps its ratio there to Peterson's NLNM, and above its
last point the acceleration stays flat (x_g ~ f^-2); both are assumptions, stated in the configs.
Ground tilt is the Rayleigh waves' theta_g(f) = (2 pi f / c_R(f)) x_g(f), with the phase speed c_R
interpolated log-log through its table and held constant outside it.

:func:`peterson_displacement_asd` gives Peterson's NLNM and NHNM from obspy as displacement ASD.

Examples
--------
>>> p = ParametricGround(lf_asd=1.0e-6, lf_f_hz=1.0e-2, lf_slope=2.0, ms_asd=3.0e-7, ms_f_hz=0.18,
...                      ms_sigma=0.6, hf_asd=5.0e-9, hf_f_hz=1.0, hf_slope=2.0)
>>> x = parametric_displacement_asd(p, [0.18])
>>> 3.0e-7 <= float(x[0]) < 3.1e-7
True
>>> site = load_site("sos_enattos")
>>> round(float(site.displacement_asd([0.1])[0]) / 1.13e-7, 2)     # sqrt(1.28e-14 m^2/Hz)
1.0
"""
from __future__ import annotations

import dataclasses
import functools
import typing
from pathlib import Path
from typing import Literal

import numpy as np

from offline_opt.config import ConfigError, Sources, load_mapping, read_json_table, read_yaml, require_asd_table, require_positive

from .tables import loglog_interp

SITES_DIR = Path(__file__).resolve().parents[1] / "configs" / "sites"
SITES = ("sos_enattos", "terziet")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ParametricGround:
    lf_asd: float  #: low-frequency term at lf_f_hz, m/sqrt(Hz)
    lf_f_hz: float
    lf_slope: float
    ms_asd: float  #: microseism peak, m/sqrt(Hz)
    ms_f_hz: float
    ms_sigma: float  #: width in natural-log frequency
    hf_asd: float  #: high-frequency term at hf_f_hz, m/sqrt(Hz)
    hf_f_hz: float
    hf_slope: float
    sources: Sources = Sources()

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "lf_asd", "lf_f_hz", "lf_slope", "ms_asd", "ms_f_hz", "ms_sigma",
                         "hf_asd", "hf_f_hz", "hf_slope")


@dataclasses.dataclass(frozen=True, kw_only=True)
class GroundParams:
    """Exactly one of ``site``, ``asd_file`` and ``parametric``; the Rayleigh speeds unless ``site``."""

    site: Literal["sos_enattos", "terziet"] | None = None
    asd_file: str | None = None  #: etiso ground-asd's JSON; relative to the configuration file's folder
    parametric: ParametricGround | None = None
    rayleigh_f_hz: tuple[float, ...] | None = None
    rayleigh_speed_m_s: tuple[float, ...] | None = None
    #: a table's log ASD averaged over a Gaussian of this standard deviation in log10 f (0: none): the
    #: measured spectra's narrow lines and 0.1-Hz steps would otherwise need colouring filters of 20 states
    smoothing_decades: float = 0.0
    sources: Sources = Sources()
    #: the sources of the defaults a file leaves out (offline_opt.config: a value not written takes these)
    DEFAULT_SOURCES: typing.ClassVar[dict] = {
        "smoothing_decades": "assumed: the default, 0: the table as it is, unsmoothed"}

    def validate(self, where: str, prefix: str) -> None:
        if not 0 <= self.smoothing_decades <= 0.5:
            raise ConfigError(f"{where}: {prefix}.smoothing_decades: must be in [0, 0.5], got {self.smoothing_decades}")
        if self.parametric is not None and self.smoothing_decades:
            raise ConfigError(f"{where}: {prefix}.smoothing_decades: only a table (site, asd_file) is smoothed")
        given = [k for k in ("site", "asd_file", "parametric") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ConfigError(f"{where}: {prefix}: give exactly one of site, asd_file, parametric (got "
                              f"{', '.join(given) or 'none'})")
        has_speeds = self.rayleigh_f_hz is not None or self.rayleigh_speed_m_s is not None
        if self.site is not None and has_speeds:
            raise ConfigError(f"{where}: {prefix}.rayleigh_f_hz: a site brings its own Rayleigh speeds")
        if self.site is None:
            if self.rayleigh_f_hz is None or self.rayleigh_speed_m_s is None:
                raise ConfigError(f"{where}: {prefix}.rayleigh_f_hz: missing required key (the Rayleigh phase speeds "
                                  "that turn x_g into ground tilt)")
            require_asd_table(where, prefix, "rayleigh_f_hz", "rayleigh_speed_m_s", self.rayleigh_f_hz,
                              self.rayleigh_speed_m_s)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SiteSpectrum:
    """A site file of ``offline_opt/configs/sites``: the Rayleigh-wave PSD and the phase speeds."""

    name: str
    psd_freq_hz: tuple[float, ...]
    psd_m2_per_hz: tuple[float, ...]  #: a PSD: m^2/Hz
    rayleigh_f_hz: tuple[float, ...]
    rayleigh_speed_m_s: tuple[float, ...]
    sources: Sources = Sources()

    def validate(self, where: str, prefix: str) -> None:
        require_asd_table(where, prefix, "psd_freq_hz", "psd_m2_per_hz", self.psd_freq_hz, self.psd_m2_per_hz)
        require_asd_table(where, prefix, "rayleigh_f_hz", "rayleigh_speed_m_s", self.rayleigh_f_hz,
                          self.rayleigh_speed_m_s)


class GroundModel:
    """x_g, theta_g and c_R as functions of frequency (Hz): ``displacement_asd``, ``tilt_asd``, ``rayleigh_speed``."""

    def __init__(self, displacement, speed_f_hz, speed_m_s, label: str):
        self._displacement = displacement
        self.speed_f_hz, self.speed_m_s = np.asarray(speed_f_hz, float), np.asarray(speed_m_s, float)
        self.label = label

    def displacement_asd(self, f_hz) -> np.ndarray:
        """Horizontal ground displacement ASD, m/sqrt(Hz)."""
        return self._displacement(np.asarray(f_hz, dtype=float))

    def rayleigh_speed(self, f_hz) -> np.ndarray:
        """Rayleigh phase speed, m/s, held constant outside the table."""
        f = np.clip(np.asarray(f_hz, float), self.speed_f_hz[0], self.speed_f_hz[-1])
        return loglog_interp(f, self.speed_f_hz, self.speed_m_s)

    def tilt_asd(self, f_hz) -> np.ndarray:
        """Ground tilt ASD from Rayleigh waves, rad/sqrt(Hz): (2 pi f / c_R) x_g."""
        f = np.asarray(f_hz, dtype=float)
        return 2 * np.pi * f / self.rayleigh_speed(f) * self.displacement_asd(f)


def parametric_displacement_asd(p: ParametricGround, f_hz) -> np.ndarray:
    """Horizontal ground displacement ASD of the parametric model, m/sqrt(Hz)."""
    f = np.asarray(f_hz, dtype=float)
    lf = p.lf_asd * (p.lf_f_hz / f) ** p.lf_slope
    ms = p.ms_asd * np.exp(-np.log(f / p.ms_f_hz) ** 2 / (2 * p.ms_sigma**2))
    hf = 2 * p.hf_asd / ((f / p.hf_f_hz) ** p.hf_slope + (p.hf_f_hz / f) ** 2)
    return np.sqrt(lf**2 + ms**2 + hf**2)


def tabulated_displacement(freq_hz, asd_m, smoothing_decades: float = 0.0):
    """x_g(f) from a table: log-log inside; the NLNM ratio of the first point below, flat acceleration above;
    then, if asked, the log ASD averaged over a Gaussian of ``smoothing_decades`` in log10 f."""
    f0, a0 = np.asarray(freq_hz, float), np.asarray(asd_m, float)
    ratio_lo = a0[0] / nlnm_displacement_asd(f0[0])

    def raw(f):
        f = np.asarray(f, float)
        out = np.exp(np.interp(np.log(f), np.log(f0), np.log(a0)))
        lo, hi = f < f0[0], f > f0[-1]
        out[lo] = ratio_lo * nlnm_displacement_asd(f[lo])
        out[hi] = a0[-1] * (f0[-1] / f[hi]) ** 2
        return out

    if not smoothing_decades:
        return raw
    sigma = smoothing_decades * np.log(10)
    u = np.linspace(-3 * sigma, 3 * sigma, 61)
    kernel = np.exp(-0.5 * (u / sigma) ** 2)
    kernel /= kernel.sum()

    def smoothed(f):
        f = np.asarray(f, float)
        lnf = np.log(f)[..., None] + u
        return np.exp(np.log(raw(np.exp(lnf))) @ kernel)

    return smoothed


def load_site(name: str, smoothing_decades: float = 0.0) -> GroundModel:
    """The ground model of a candidate site from its file (``offline_opt/configs/sites/NAME.yaml``)."""
    path = SITES_DIR / f"{name}.yaml"
    s = load_mapping(SiteSpectrum, read_yaml(path), where=str(path))
    return GroundModel(tabulated_displacement(s.psd_freq_hz, np.sqrt(s.psd_m2_per_hz), smoothing_decades),
                       s.rayleigh_f_hz, s.rayleigh_speed_m_s, f"site {name}")


def read_asd_file(path, where: str = "") -> tuple[np.ndarray, np.ndarray]:
    """(freq_hz, displacement_asd) of an ``etiso ground-asd`` JSON file, checked; errors name the file and key."""
    path = Path(path)
    f, a = read_json_table(path, "displacement_asd", "etiso ground-asd", where=where, key="ground.asd_file")
    keep = np.isfinite(f) & np.isfinite(a) & (f > 0) & (a > 0)  # a percentile is NaN where no segment reached
    f, a = f[keep], a[keep]
    order = np.argsort(f)
    f, a = f[order], a[order]
    require_asd_table(str(path), "", "freq_hz", "displacement_asd", tuple(f), tuple(a))
    return f, a


def ground_model(p: GroundParams, config_dir: str | Path = ".") -> GroundModel:
    """The configuration's ground (``config_dir``: the folder a relative ``asd_file`` is taken from)."""
    if p.site is not None:
        return load_site(p.site, p.smoothing_decades)
    if p.asd_file is not None:
        path = Path(p.asd_file)
        path = path if path.is_absolute() else Path(config_dir) / path
        f, a = read_asd_file(path)
        return GroundModel(tabulated_displacement(f, a, p.smoothing_decades), p.rayleigh_f_hz, p.rayleigh_speed_m_s,
                           f"asd_file {path.name}")
    return GroundModel(lambda f: parametric_displacement_asd(p.parametric, f), p.rayleigh_f_hz,
                       p.rayleigh_speed_m_s, "parametric")


@functools.lru_cache(maxsize=None)
def peterson_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(periods in s, NLNM, NHNM in dB re 1 (m/s^2)^2/Hz): the table behind obspy's ``get_nlnm`` and
    ``get_nhnm``, read from obspy's own file without importing ``obspy.signal`` (whose import took 1.0 s of
    an ``etiso analyze``).  ``tests/models/test_ground.py`` holds it to obspy's functions."""
    import importlib.util

    spec = importlib.util.find_spec("obspy")  # the package's place, not its import
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("Peterson's NLNM and NHNM are read from obspy's tables: pip install obspy")
    path = Path(list(spec.submodule_search_locations)[0]) / "signal" / "data" / "noise_models.npz"
    with np.load(path) as data:
        return data["model_periods"].copy(), data["low_noise"].copy(), data["high_noise"].copy()


def _nlnm():
    periods, low, _high = peterson_tables()
    return periods, low


def _nhnm():
    periods, _low, high = peterson_tables()
    return periods, high


def _peterson(getter) -> tuple[np.ndarray, np.ndarray]:
    """(frequency, acceleration PSD in dB re 1 (m/s^2)^2/Hz) of one of Peterson's models, ascending."""
    periods, db = getter()
    order = np.argsort(1 / periods)
    fr, acc_db = (1 / periods)[order], db[order]
    return fr, acc_db


def nlnm_displacement_asd(f_hz) -> np.ndarray:
    """Peterson's NLNM as displacement ASD, m/sqrt(Hz), defined everywhere: beyond obspy's table (1e-5 to
    10 Hz) its end accelerations are held."""
    f = np.asarray(f_hz, dtype=float)
    fr, acc_db = _peterson(_nlnm)
    return np.sqrt(10 ** (np.interp(np.log(f), np.log(fr), acc_db) / 10)) / (2 * np.pi * f) ** 2


def peterson_displacement_asd(f_hz) -> tuple[np.ndarray, np.ndarray]:
    """Peterson's NLNM and NHNM (obspy) as displacement ASD in m/sqrt(Hz).

    obspy tabulates them for periods 0.1 s to 1e5 s, so outside 1e-5-10 Hz
    the result is NaN.
    """
    f = np.asarray(f_hz, dtype=float)
    out = []
    for getter in (_nlnm, _nhnm):
        fr, acc_db = _peterson(getter)
        vals = np.interp(np.log(f), np.log(fr), acc_db, left=np.nan, right=np.nan)
        out.append(np.sqrt(10 ** (vals / 10)) / (2 * np.pi * f) ** 2)
    return out[0], out[1]
