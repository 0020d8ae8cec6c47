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
>>> from pathlib import Path

from pathlib import Path

import numpy as np
>>> bool(np.all(nm.xi("x", [0.1, 1.0]) < nm.asd("x", "dist", [0.1, 1.0])))
True
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .acausal import acausal_optimum
from .brs import brs_tilt_noise_asd
from .configuration import Configuration
from .ground import ground_model
from .hoqi import hoqi_asd
from .isi import IsiModel
from .reference_mass import ReferenceMass
from .sources import source as graph_source
from .t360 import t360_displacement_asd
from .tilt import tilt_coupling_regularised

LOOPS = ("theta", "x")
SOURCES = ("dist", "disp", "sens")


class NoiseModels:
    """ASD functions of frequency (Hz) for one configuration."""

    def __init__(self, cfg: Configuration):
        self.cfg = cfg
        self.isi = IsiModel(cfg.isi)
        self.ground_model = ground_model(cfg.ground, Path(cfg.path).parent if cfg.path else ".")
        self._g2p = self.isi.ground_to_platform()
        self.reference_mass = ReferenceMass(cfg.sensors.reference_mass) if cfg.sensors.kind == "omnisens" else None
        self._measured = {}
        if cfg.sensors.noise_files is not None:
            from .noise_files import read_noise_file

            from .configuration import noise_file_paths

            base = Path(cfg.path).parent if cfg.path else Path(".")
            self._measured = {name: read_noise_file(p) for name, p in noise_file_paths(cfg.sensors.noise_files,
                                                                                     base).items()}

    def measured(self, name: str, f_hz, model) -> np.ndarray:
        """Source ``name``'s ASD at ``f_hz``: the measured file's where the configuration names one (log-log
        interpolated over its frequencies; beyond them the model's shape, ``model(f)``, held to the file's end
        values, so there is no step), else the model's."""
        f = np.asarray(f_hz, float)
        if name not in self._measured:
            return np.asarray(model(f), float)
        fm, am = self._measured[name]
        inside = np.exp(np.interp(np.log(np.clip(f, fm[0], fm[-1])), np.log(fm), np.log(am)))
        lo, hi = f < fm[0], f > fm[-1]
        if not (np.any(lo) or np.any(hi)):
            return inside
        at_edges = np.asarray(model(np.array([fm[0], fm[-1]])), float)
        held = np.asarray(model(f), float) * np.where(lo, am[0] / at_edges[0], am[-1] / at_edges[1])
        return np.where(lo | hi, held, inside)

    def lambda_x(self, f_hz) -> np.ndarray:
        """lambda_x(j 2 pi f) = (s + w_z) / (s + w_p)."""
        w = self.cfg.weights
        s = 2j * np.pi * np.asarray(f_hz, float)
        return (s + 2 * np.pi * w.lambda_zero_hz) / (s + 2 * np.pi * w.lambda_pole_hz)

    def ground(self, loop: str, f_hz) -> np.ndarray:
        return self.ground_model.displacement_asd(f_hz) if loop == "x" else self.ground_model.tilt_asd(f_hz)

    def transmissibility(self, loop: str, f_hz) -> np.ndarray:
        """Diagonal ground-to-platform response G~ of the coupled ISI."""
        i = 0 if loop == "x" else 1
        return self._g2p.freqresp(f_hz)[i, i]

    def hoqi(self, f_hz) -> np.ndarray:
        return hoqi_asd(self.cfg.hoqi, f_hz)

    @property
    def coupled(self) -> bool:
        """The configuration designs on the coupled ISI (synthesis.design_plant), so its xi is the coupled one."""
        return self.cfg.synthesis.design_plant == "coupled"

    def asd(self, loop: str, source: str, f_hz, coupled: bool | None = None, weighted: bool = True) -> np.ndarray:
        """One of the paper's three noise sources of a loop (``dist``, ``disp``, ``sens``), SI/sqrt(Hz).

        ``coupled`` (default: the configuration's design plant): ``dist`` is the coupled ISI's open-loop
        platform motion from both ground inputs, and the horizontal inertial sensor's ``sens`` holds its tilt
        term T theta at the coupled theta optimum xi_theta (where the paper's structure puts it; with
        synthesis.tilt_subtraction, at the tilt sensor's own noise, which the subtraction puts there).
        ``weighted``: the x ground with the design weight lambda_x, as P holds it (False: the physical ground).
        """
        f = np.asarray(f_hz, dtype=float)
        if loop not in LOOPS or source not in SOURCES:
            raise KeyError(f"unknown loop/source {loop}/{source}")
        coupled = self.coupled if coupled is None else coupled
        if source == "dist":
            x_g = self.ground("x", f) * (np.abs(self.lambda_x(f)) if weighted else 1.0)
            if not coupled:
                return np.abs(self.transmissibility(loop, f)) * (x_g if loop == "x" else self.ground("theta", f))
            G = self._g2p.freqresp(f)[0 if loop == "x" else 1]  # this loop's response to [x_g, theta_g]
            return np.hypot(np.abs(G[0]) * x_g, np.abs(G[1]) * self.ground("theta", f))
        if source == "disp":  # the displacement sensor as a measure of the inertial motion: ground and readout
            return np.hypot(graph_source(f"{loop}_g").asd(self, f), graph_source(f"hoqi_{loop}").asd(self, f))
        own = graph_source(f"inertial_{loop}").asd(self, f)
        if loop == "theta" or not coupled:
            return own
        tilt_at = (graph_source("inertial_theta").asd(self, f) if self.cfg.synthesis.tilt_subtraction
                   else self.xi("theta", f, coupled=True, weighted=weighted))
        return np.hypot(own, np.abs(self.tilt(f)) * tilt_at)

    def tilt(self, f_hz) -> np.ndarray:
        """The horizontal inertial sensor's tilt coupling T(j w), regularised as in P (offline_opt.models.tilt)."""
        return tilt_coupling_regularised(f_hz, self.cfg.fit.g_tilt, self.cfg.fit.tilt_eps_hz)

    def inertial_noise(self, loop: str, f_hz) -> np.ndarray:
        f = np.asarray(f_hz, dtype=float)
        s = self.cfg.sensors
        if s.kind == "omnisens":
            rm = self.reference_mass
            return rm.x_noise_asd(f, self.hoqi(f)) if loop == "x" else rm.theta_noise_asd(f, self.hoqi(f))
        if loop == "x":
            return t360_displacement_asd(s.t360, f)
        return brs_tilt_noise_asd(s.brs, f, self.hoqi(f))

    def xi(self, loop: str, f_hz, coupled: bool | None = None, weighted: bool = True) -> np.ndarray:
        """The acausal optimum of a loop (see :meth:`asd` for ``coupled`` and ``weighted``)."""
        return acausal_optimum(*(self.asd(loop, src, f_hz, coupled, weighted) for src in SOURCES))
