"""Ground translation and tilt for a high-noise deep site.

The paper used the 90th percentile of the GIGS seismometer at LNGS in
December 2023, which cannot be downloaded here.  We build a parametric model
of horizontal ground displacement, a sum in power of three terms::

    x_g(f)^2 = (A_lf (f_lf / f)^p_lf)^2                       low-frequency rise
             + (A_ms exp(-ln(f / f_ms)^2 / (2 sigma^2)))^2      secondary microseism
             + (2 A_hf / ((f / f_hf)^p_hf + (f_hf / f)^2))^2    cultural hump at f_hf and its tail

and ground tilt from Rayleigh waves, theta_g(f) = (2 pi f / c_R(f)) x_g(f),
with the phase speed c_R(f) interpolated log-log through a table.  The shipped
values (config ``ground``) put the microseism of a stormy-winter deep site at
3e-7 m/sqrt(Hz), about twice the Sos Enattos Rayleigh figure, with the
Sos Enattos phase speeds (``shared/reference/noise_anchors.md``).

:func:`peterson_displacement_asd` gives Peterson's NLNM and NHNM from obspy
as displacement ASD, for the comparison that ``etiso models`` reports.
The real-data path (MiniSEED + response -> percentile ASD) is
:mod:`offline_opt.models.ground_records`.

Examples
--------
>>> p = GroundParams(lf_asd=1.0e-6, lf_f_hz=1.0e-2, lf_slope=2.0, ms_asd=3.0e-7, ms_f_hz=0.18,
...                  ms_sigma=0.6, hf_asd=5.0e-9, hf_f_hz=1.0, hf_slope=2.0,
...                  rayleigh_f_hz=(0.1, 1.0, 10.0), rayleigh_speed_m_s=(3500.0, 2600.0, 1200.0))
>>> x = ground_displacement_asd(p, [0.18])
>>> 3.0e-7 <= float(x[0]) < 3.1e-7
True
"""
from __future__ import annotations

import dataclasses

import numpy as np

from offline_opt.config import require_asd_table, require_positive
from .t360 import loglog_interp


@dataclasses.dataclass(frozen=True, kw_only=True)
class GroundParams:
    lf_asd: float  #: low-frequency term at lf_f_hz, m/sqrt(Hz)
    lf_f_hz: float
    lf_slope: float
    ms_asd: float  #: microseism peak, m/sqrt(Hz)
    ms_f_hz: float
    ms_sigma: float  #: width in natural-log frequency
    hf_asd: float  #: high-frequency term at hf_f_hz, m/sqrt(Hz)
    hf_f_hz: float
    hf_slope: float
    rayleigh_f_hz: tuple[float, ...]
    rayleigh_speed_m_s: tuple[float, ...]
    source: str = ""

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "lf_asd", "lf_f_hz", "lf_slope", "ms_asd", "ms_f_hz", "ms_sigma",
                         "hf_asd", "hf_f_hz", "hf_slope")
        require_asd_table(where, prefix, "rayleigh_f_hz", "rayleigh_speed_m_s", self.rayleigh_f_hz, self.rayleigh_speed_m_s)


def ground_displacement_asd(p: GroundParams, f_hz) -> np.ndarray:
    """Horizontal ground displacement ASD, m/sqrt(Hz)."""
    f = np.asarray(f_hz, dtype=float)
    lf = p.lf_asd * (p.lf_f_hz / f) ** p.lf_slope
    ms = p.ms_asd * np.exp(-np.log(f / p.ms_f_hz) ** 2 / (2 * p.ms_sigma**2))
    hf = 2 * p.hf_asd / ((f / p.hf_f_hz) ** p.hf_slope + (p.hf_f_hz / f) ** 2)
    return np.sqrt(lf**2 + ms**2 + hf**2)


def rayleigh_speed(p: GroundParams, f_hz) -> np.ndarray:
    """Rayleigh phase speed, m/s, held constant outside the table."""
    f = np.clip(np.asarray(f_hz, float), p.rayleigh_f_hz[0], p.rayleigh_f_hz[-1])
    return loglog_interp(f, p.rayleigh_f_hz, p.rayleigh_speed_m_s)


def ground_tilt_asd(p: GroundParams, f_hz) -> np.ndarray:
    """Ground tilt ASD from Rayleigh waves, rad/sqrt(Hz): (2 pi f / c_R) x_g."""
    f = np.asarray(f_hz, dtype=float)
    return 2 * np.pi * f / rayleigh_speed(p, f) * ground_displacement_asd(p, f)


def peterson_displacement_asd(f_hz) -> tuple[np.ndarray, np.ndarray]:
    """Peterson's NLNM and NHNM (obspy) as displacement ASD in m/sqrt(Hz).

    obspy tabulates them for periods 0.1 s to 1e5 s, so outside 1e-5-10 Hz
    the result is NaN.
    """
    from obspy.signal.spectral_estimation import get_nhnm, get_nlnm

    f = np.asarray(f_hz, dtype=float)
    out = []
    for getter in (get_nlnm, get_nhnm):
        periods, db = getter()  # dB re 1 (m/s^2)^2/Hz
        order = np.argsort(1 / periods)
        fr, acc_db = (1 / periods)[order], db[order]
        vals = np.interp(np.log(f), np.log(fr), acc_db, left=np.nan, right=np.nan)
        out.append(np.sqrt(10 ** (vals / 10)) / (2 * np.pi * f) ** 2)
    return out[0], out[1]
