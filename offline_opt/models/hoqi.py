"""HoQI displacement-sensor noise.

The Homodyne Quadrature Interferometer (Cooper et al. 2018, CQG 35 095007) is
used for the ISI's platform-to-ground displacement sensors and for the
OmniSens reference-mass readout.  Its noise is modelled as a white floor plus
a low-frequency power law, summed in power::

    n(f) = sqrt(floor**2 + (asd_at_ref * (f_ref / f)**slope)**2)   [m/sqrt(Hz)]

The two anchor figures (about 2e-14 m/sqrt(Hz) at high frequency and about
7e-11 m/sqrt(Hz) at 10 mHz) are from ``shared/reference/noise_anchors.md``,
marked there as not checked against the paper; the slope 1.5 is our choice to
join them smoothly.  The colouring filter fitted to this curve is the
project's "HoQI fit".

Examples
--------
>>> p = HoqiParams(floor_asd=2.0e-14, asd_at_ref=7.0e-11, f_ref_hz=1.0e-2, slope=1.5)
>>> float(hoqi_asd(p, [1.0e-2])[0]) > 7.0e-11
True
"""
from __future__ import annotations

import dataclasses

import numpy as np

from offline_opt.config import require_positive


@dataclasses.dataclass(frozen=True, kw_only=True)
class HoqiParams:
    floor_asd: float  #: white floor, m/sqrt(Hz)
    asd_at_ref: float  #: low-frequency term at f_ref_hz, m/sqrt(Hz)
    f_ref_hz: float
    slope: float  #: power-law exponent of the low-frequency term
    source: str = ""

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "floor_asd", "asd_at_ref", "f_ref_hz", "slope")


def hoqi_asd(params: HoqiParams, f_hz) -> np.ndarray:
    """HoQI displacement noise ASD in m/sqrt(Hz)."""
    f = np.asarray(f_hz, dtype=float)
    return np.hypot(params.floor_asd, params.asd_at_ref * (params.f_ref_hz / f) ** params.slope)
