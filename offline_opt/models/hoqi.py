"""HoQI displacement-sensor noise.

The Homodyne Quadrature Interferometer (Cooper et al. 2018, CQG 35 095007) reads the ISI's platform-to-ground
displacement sensors and the OmniSens reference mass (and, as the paper's upgrade, the BRS).  Its readout
noise is a table of ASD in m/sqrt(Hz), interpolated log-log with the end slopes continued (the project's
"HoQI fit" is the colouring filter fitted to it).

The shipped table has no direct public measurement behind it: it is pygwinc's rotation self-noise of a 6D
interferometric inertial isolator of the OmniSens family (``seismic_BSC_ISI_6D``, after Mow-Lowry and
Martynov, arXiv 1801.01468) referred back to one interferometer through the OmniSens geometry, n = theta
sqrt(2) p_r (the configs say so, number by number).

Examples
--------
>>> p = HoqiParams(freq_hz=(0.01, 1.0), asd_m=(1.0e-11, 1.0e-13))
>>> f"{float(hoqi_asd(p, [0.1])[0]):.1e}"
'1.0e-12'
"""
from __future__ import annotations

import dataclasses

import numpy as np

from offline_opt.config import Sources, require_asd_table

from .tables import loglog_interp


@dataclasses.dataclass(frozen=True, kw_only=True)
class HoqiParams:
    freq_hz: tuple[float, ...]
    asd_m: tuple[float, ...]  #: readout noise ASD, m/sqrt(Hz)
    sources: Sources = Sources()

    def validate(self, where: str, prefix: str) -> None:
        require_asd_table(where, prefix, "freq_hz", "asd_m", self.freq_hz, self.asd_m)


def hoqi_asd(params: HoqiParams, f_hz) -> np.ndarray:
    """HoQI displacement noise ASD in m/sqrt(Hz)."""
    return loglog_interp(f_hz, params.freq_hz, params.asd_m)
