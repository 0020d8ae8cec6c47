"""Every amplitude spectrum a configuration needs, in SI units, per loop.

For each loop (``"x"`` in m, ``"theta"`` in rad) :class:`NoiseModels` gives the
three noise sources of the paper's Sec. 3:

* ``dist``: platform motion the ground causes, |G~| g (and lambda_x for x);
* ``disp``: the ISI displacement sensor seen as a measurement of the platform's
  inertial motion: ground and readout summed in power (d = theta l - g l + n);
* ``sens``: the inertial sensor's inertial-equivalent self-noise;

(``disp`` and ``sens`` from the graph's sources, :mod:`offline_opt.models.sources`)

and xi, the acausal optimum of the three.

Examples
--------
>>> from offline_opt.models.configuration import load_configuration
>>> nm = NoiseModels(load_configuration("omnisens"))
>>> import numpy as np
>>> bool(np.all(nm.xi("x", [0.1, 1.0]) < nm.asd("x", "dist", [0.1, 1.0])))
True
"""
from __future__ import annotations

import numpy as np

from .acausal import acausal_optimum
from .brs import brs_tilt_noise_asd
from .configuration import Configuration
from .ground import ground_displacement_asd, ground_tilt_asd
from .hoqi import hoqi_asd
from .isi import IsiModel
from .reference_mass import ReferenceMass
from .sources import source as graph_source
from .t360 import t360_displacement_asd

LOOPS = ("theta", "x")
SOURCES = ("dist", "disp", "sens")


class NoiseModels:
    """ASD functions of frequency (Hz) for one configuration."""

    def __init__(self, cfg: Configuration):
        self.cfg = cfg
        self.isi = IsiModel(cfg.isi)
        self._g2p = self.isi.ground_to_platform()
        self.reference_mass = ReferenceMass(cfg.sensors.reference_mass) if cfg.sensors.kind == "omnisens" else None

    def lambda_x(self, f_hz) -> np.ndarray:
        """lambda_x(j 2 pi f) = (s + w_z) / (s + w_p)."""
        w = self.cfg.weights
        s = 2j * np.pi * np.asarray(f_hz, float)
        return (s + 2 * np.pi * w.lambda_zero_hz) / (s + 2 * np.pi * w.lambda_pole_hz)

    def ground(self, loop: str, f_hz) -> np.ndarray:
        return ground_displacement_asd(self.cfg.ground, f_hz) if loop == "x" else ground_tilt_asd(self.cfg.ground, f_hz)

    def transmissibility(self, loop: str, f_hz) -> np.ndarray:
        """Diagonal ground-to-platform response G~ of the coupled ISI."""
        i = 0 if loop == "x" else 1
        return self._g2p.freqresp(f_hz)[i, i]

    def hoqi(self, f_hz) -> np.ndarray:
        return hoqi_asd(self.cfg.hoqi, f_hz)

    def asd(self, loop: str, source: str, f_hz) -> np.ndarray:
        f = np.asarray(f_hz, dtype=float)
        if loop not in LOOPS or source not in SOURCES:
            raise KeyError(f"unknown loop/source {loop}/{source}")
        if source == "dist":
            a = np.abs(self.transmissibility(loop, f)) * self.ground(loop, f)
            return a * np.abs(self.lambda_x(f)) if loop == "x" else a
        if source == "disp":  # the displacement sensor as a measure of the inertial motion: ground and readout
            return np.hypot(graph_source(f"{loop}_g").asd(self, f), graph_source(f"hoqi_{loop}").asd(self, f))
        return graph_source(f"inertial_{loop}").asd(self, f)

    def inertial_noise(self, loop: str, f_hz) -> np.ndarray:
        f = np.asarray(f_hz, dtype=float)
        s = self.cfg.sensors
        if s.kind == "omnisens":
            rm = self.reference_mass
            return rm.x_noise_asd(f, self.hoqi(f)) if loop == "x" else rm.theta_noise_asd(f, self.hoqi(f))
        if loop == "x":
            return t360_displacement_asd(s.t360, f)
        return brs_tilt_noise_asd(s.brs, f, self.hoqi(f))

    def xi(self, loop: str, f_hz) -> np.ndarray:
        return acausal_optimum(*(self.asd(loop, src, f_hz) for src in SOURCES))
