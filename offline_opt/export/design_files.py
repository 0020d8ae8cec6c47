"""The exported design: filters.json, a LIGO foton file, plant.npz and summary.json.

These files are the contract later stages read (the controller node, the
analysis).  Filters are exported in SI: H_theta, H_x dimensionless; K_theta
in N m/rad; K_x in N/m (the optimiser's nm / acceleration-basis scaling is
undone here).  Every file is written through a temporary file and a rename.
"""
from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from offline_opt.atomic import write_bytes_atomic, write_text_atomic
from offline_opt.plant.discretise import tustin_sos_from_zpk
from offline_opt.plant.genplant import GeneralizedPlant
from offline_opt.statespace import StateSpace, ss_to_zpk

from .foton import foton_text

FORMAT = "et-isolation filters v1"
DISCRETISATION = "bilinear (Tustin), no prewarping"
IO = {
    "H_theta": ("y1: inertial minus displacement tilt, rad", "u1: rad, added to y2"),
    "K_theta": ("y2: blended tilt, rad", "u2: torque about y, N m (positive feedback: the sign is in P)"),
    "H_x": ("y3: inertial minus displacement x, m", "u3: m, added to y4"),
    "K_x": ("y4: blended x, m", "u4: force along x, N (positive feedback: the sign is in P)"),
}


def _pairs(roots) -> list[list[float]]:
    return [[float(np.real(r)), float(np.imag(r))] for r in roots]


def filter_record(name: str, sys: StateSpace, fs: float) -> dict:
    z, p, k = ss_to_zpk(sys)
    sos = tustin_sos_from_zpk(z, p, k, fs)
    return {
        "input": IO[name][0],
        "output": IO[name][1],
        "order": int(sys.nstates),
        "zpk": {"zeros_rad_s": _pairs(z), "poles_rad_s": _pairs(p), "gain": float(k)},
        "ss": {"A": sys.A.tolist(), "B": sys.B.tolist(), "C": sys.C.tolist(), "D": sys.D.tolist()},
        "sos": sos.tolist(),
    }


def filters_document(gp: GeneralizedPlant, si: dict[str, StateSpace], fs: float) -> dict:
    from offline_opt.plant.sampled_graph import design_structure
    from offline_opt.synthesis.engagement import engagement

    records = {name: filter_record(name, sys, fs) for name, sys in si.items()}
    sos = {name: np.array(r["sos"]) for name, r in records.items()}
    return {
        "format": FORMAT,
        "config": gp.config.name,
        "fs_hz": float(fs),
        "discretisation": DISCRETISATION,
        "interconnection": "u1 = H_theta(y1), u2 = K_theta(y2), u3 = H_x(y3), u4 = K_x(y4); "
                           "y2 = displacement + H_theta (inertial - displacement), likewise y4; "
                           "positive feedback u = K y with the minus signs inside the plant",
        "units": "SI: s in rad/s, roots in rad/s, K_theta N m/rad, K_x N/m, H dimensionless",
        "filters": records,
        "structure": structure_record(design_structure(gp.config, fs)),
        "engagement": engagement(gp.config, sos, fs),
        **calibration_section(gp.config, fs),
    }


def calibration_section(cfg, fs: float) -> dict:
    """filters.json's ``calibration`` (with ``chain.response: instrument``; else nothing): per controller input,
    the filter that undoes its instrument's nominal response (offline_opt.models.instruments.calibration),
    its zpk (rad/s), its sections at fs and the unit it reads."""
    from offline_opt.models.instruments import channel_calibration, channel_response
    from offline_opt.runtime.filter_file import CALIBRATED_INPUTS

    if not cfg.chain.active:
        return {}
    out = {}
    for name in CALIBRATED_INPUTS:
        response = channel_response(cfg, name, actual=False)
        c = channel_calibration(cfg, name)
        out[name] = {"input": f"{name} as its instrument outputs it, {c.unit_in}",
                     "output": f"{name} in {c.unit_out}, the response undone over the design band",
                     "unit_in": c.unit_in, "unit_out": c.unit_out,
                     "zpk": {"zeros_rad_s": _pairs(c.zeros), "poles_rad_s": _pairs(c.poles), "gain": float(c.gain)},
                     "inverts": {"zeros_rad_s": _pairs(response.zeros), "poles_rad_s": _pairs(response.poles),
                                 "gain": float(response.gain)},
                     "sos": c.sos(fs).tolist()}
    return {"calibration": out}


def structure_record(structure) -> dict:
    """filters.json's ``structure``: [F_x, tau_y] = actuation_matrix [x command, theta command] (SI), and the
    tilt coupling's sections when the x inertial sensor is corrected as x_in - T theta_in (null: not)."""
    return {"actuation_matrix": [list(map(float, row)) for row in structure.actuation],
            "tilt_subtraction_sos": None if structure.tilt_sos is None else np.asarray(structure.tilt_sos).tolist(),
            "note": "F_x, tau_y = -gain * actuation_matrix @ [u4, u2]; with tilt_subtraction_sos the controller "
                    "blends x_inertial - T(theta_inertial)"}


def plant_npz_bytes(gp: GeneralizedPlant) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, A=gp.ss.A, B=gp.ss.B, C=gp.ss.C, D=gp.ss.D, inputs=np.array(gp.inputs), outputs=np.array(gp.outputs),
             units=np.array(["P in nm / nrad, u2 and u4 in the acceleration basis (nrad/s^2, nm/s^2); SI filters "
                             "map to these as K_scaled = K_SI / factor with factors to_si"]),
             to_si_names=np.array(list(gp.to_si)), to_si_factors=np.array(list(gp.to_si.values()), float))
    return buf.getvalue()


def write_design(out_dir: Path, gp: GeneralizedPlant, doc: dict, summary: dict, overwrite: bool) -> list[Path]:
    """Write the four files; refuses to replace existing ones unless ``overwrite``."""
    out_dir = Path(out_dir)
    targets = [out_dir / n for n in ("filters.json", "filters_foton.txt", "plant.npz", "summary.json")]
    existing = [str(t) for t in targets if t.exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{', '.join(existing)} already exist(s) (pass --force to overwrite)")
    write_text_atomic(targets[0], json.dumps(doc, indent=1), overwrite=overwrite)
    write_text_atomic(targets[1], foton_text(doc), overwrite=overwrite)
    write_bytes_atomic(targets[2], plant_npz_bytes(gp), overwrite=overwrite)
    write_text_atomic(targets[3], json.dumps(summary, indent=1), overwrite=overwrite)
    return targets
