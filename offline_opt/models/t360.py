"""Trillium 360 horizontal self-noise.

The paper takes the T360's acceleration noise from the manufacturer's
datasheet.  No public table of it could be checked here (the Nanometrics
datasheet states a self-noise below Peterson's NLNM over its band).  The
config therefore carries a table of acceleration ASD in nm/s^2/sqrt(Hz) with
its source; the shipped values are the Trillium 240 specification self-noise
from B. Lantz's public ``SEI_sensor_noise.m`` (``T240spec``; checked, and
the 0.08-0.23 Hz floor also in pygwinc), the T360's predecessor in the same
role, converted with a = omega^2 x.  Between table points the ASD is
interpolated linearly in log-log; outside, the end slopes continue.

Examples
--------
>>> p = T360Params(freq_hz=(0.01, 0.1, 1.0, 10.0), accel_asd_nm_s2=(0.553, 0.312, 0.434, 3.95))
>>> f"{float(t360_accel_asd(p, [0.1])[0]):.3g}"   # m/s^2/sqrt(Hz)
'3.12e-10'
"""
from __future__ import annotations

import dataclasses

import numpy as np

from offline_opt.config import Sources, require_asd_table

from .tables import loglog_interp


@dataclasses.dataclass(frozen=True, kw_only=True)
class T360Params:
    freq_hz: tuple[float, ...]
    accel_asd_nm_s2: tuple[float, ...]  #: nm/s^2/sqrt(Hz)
    sources: Sources = Sources()

    def validate(self, where: str, prefix: str) -> None:
        require_asd_table(where, prefix, "freq_hz", "accel_asd_nm_s2", self.freq_hz, self.accel_asd_nm_s2)


def t360_accel_asd(p: T360Params, f_hz) -> np.ndarray:
    """Horizontal acceleration self-noise, m/s^2/sqrt(Hz)."""
    return loglog_interp(f_hz, p.freq_hz, p.accel_asd_nm_s2) * 1e-9


def t360_displacement_asd(p: T360Params, f_hz) -> np.ndarray:
    """The same as displacement, m/sqrt(Hz)."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    return t360_accel_asd(p, f_hz) / w**2
