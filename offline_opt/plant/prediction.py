"""What a design promises: the platform's motion on the design plant, per noise source, in SI.

The generalized plant's inputs are unit white noise through colouring fits (and, for ground x, the design
weight lambda_x).  For a prediction each input's colouring is replaced by the exact model ASD of the
physical source it stands for, lambda_x left out; the loops are closed on P's internal signals ``x`` and
``theta``::

    T_s = P_s,w + P_s,u K (I - P_y,u K)^-1 P_y,w,   s in {x, theta},  K = diag(H_theta, K_theta, H_x, K_x)

The sources (``SOURCE_OF_INPUT``): on the coupled plant the graph's six (ground x and tilt, HoQI readouts,
inertial sensors; offline_opt.models.sources), so that the prediction holds the same physics as the node
graph; on the paper's diagonal plant the displacement sensor's error is one source (ground and readout in
power), as its P has it.

Examples
--------
>>> import numpy as np
>>> from offline_opt.models.configuration import load_configuration
>>> from offline_opt.models.noise_models import NoiseModels
>>> from offline_opt.plant.genplant import build_generalized_plant
>>> from offline_opt.statespace import StateSpace
>>> gp = build_generalized_plant(load_configuration("omnisens"))
>>> off = [StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.0]])] * 4   # no control
>>> pred = platform_prediction(gp, off, [0.05])
>>> bool(abs(pred.total("x")[0] / NoiseModels(gp.config).ground("x", [0.05])[0] - 1) < 0.05)   # follows the ground
True
"""
from __future__ import annotations

import dataclasses

import numpy as np

from offline_opt.models.noise_models import NoiseModels
from offline_opt.models.sources import source as graph_source

from .genplant import NM, GeneralizedPlant

#: P's noise inputs and what they stand for: (label, loop, ASD(models, f) in SI) per input and plant kind.
SOURCE_OF_INPUT = {
    "coupled": {
        "w_x_dist": ("x_g", "x"), "w_theta_dist": ("theta_g", "theta"),
        "w_x_disp": ("hoqi_x", "x"), "w_theta_disp": ("hoqi_theta", "theta"),
        "w_x_sens": ("inertial_x", "x"), "w_theta_sens": ("inertial_theta", "theta"),
    },
    "diagonal": {
        "w_x_dist": ("x_g", "x"), "w_theta_dist": ("theta_g", "theta"),
        "w_x_disp": ("disp_x", "x"), "w_theta_disp": ("disp_theta", "theta"),
        "w_x_sens": ("inertial_x", "x"), "w_theta_sens": ("inertial_theta", "theta"),
    },
}
UNIT = {"x": "m", "theta": "rad"}


@dataclasses.dataclass
class Prediction:
    """Per-source ASDs of the platform's x (m/sqrt(Hz)) and theta (rad/sqrt(Hz)) on ``f_hz``."""

    f_hz: np.ndarray
    sources: dict  #: {"x": {source: ASD}, "theta": {...}}

    def total(self, loop: str) -> np.ndarray:
        return np.sqrt(np.sum([a**2 for a in self.sources[loop].values()], axis=0))


def _source_asd(models: NoiseModels, name: str, f) -> np.ndarray:
    if name.startswith("disp_"):  # the diagonal P's displacement-sensor error: ground and readout in power
        return models.asd(name[5:], "disp", f)
    return graph_source(name).asd(models, f)


def _unit_colouring(gp: GeneralizedPlant, f: np.ndarray) -> dict:
    """Block responses that turn each noise input into its physical source in P's units (nm, nrad)."""
    one = np.ones(f.size, complex)
    if gp.coupled:
        return {"ground_x": one, "ground_theta": one, "hoqi_x": one, "hoqi_theta": one,
                "eta_x_sens": one, "eta_theta_sens": one}
    G = gp.blocks["G_ground"].freqresp(f)
    return {"eta_x_dist": G[0, 0], "eta_theta_dist": G[1, 1], "eta_x_disp": one, "eta_theta_disp": one,
            "eta_x_sens": one, "eta_theta_sens": one}


def platform_prediction(gp: GeneralizedPlant, filters_scaled, f_hz) -> Prediction:
    """The design's platform motion per source (SI) with filters [H_theta, K_theta, H_x, K_x] in P's units."""
    f = np.atleast_1d(np.asarray(f_hz, float))
    overrides = _unit_colouring(gp, f)
    S = gp.signal_response(f, ["x", "theta"], overrides)  # (2, 10, nf)
    Y = gp.signal_response(f, ["y1", "y2", "y3", "y4"], overrides)  # (4, 10, nf)
    K = np.array([flt.freqresp(f)[0, 0] for flt in filters_scaled])  # (4, nf)
    nw = 6
    S, Y, K = np.moveaxis(S, -1, 0), np.moveaxis(Y, -1, 0), K.T  # (nf, ., .)
    Kd = K[:, :, None] * np.eye(4)
    closed = S[:, :, :nw] + S[:, :, nw:] @ Kd @ np.linalg.solve(np.eye(4) - Y[:, :, nw:] @ Kd, Y[:, :, :nw])
    models = NoiseModels(gp.config)
    kind = "coupled" if gp.coupled else "diagonal"
    out = {"x": {}, "theta": {}}
    for j, name in enumerate(gp.inputs[:nw]):
        label, _loop = SOURCE_OF_INPUT[kind][name]
        asd = _source_asd(models, label, f) * NM  # the source in P's units
        for i, loop in enumerate(("x", "theta")):
            out[loop][label] = np.abs(closed[:, i, j]) * asd / NM
    return Prediction(f, out)
