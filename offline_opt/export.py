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
import scipy.signal

from .atomic import write_bytes_atomic, write_text_atomic
from .genplant import GeneralizedPlant
from .statespace import StateSpace

FORMAT = "et-isolation filters v1"
DISCRETISATION = "bilinear (Tustin), no prewarping"
IO = {
    "H_theta": ("y1: inertial minus displacement tilt, rad", "u1: rad, added to y2"),
    "K_theta": ("y2: blended tilt, rad", "u2: torque about y, N m (positive feedback: the sign is in P)"),
    "H_x": ("y3: inertial minus displacement x, m", "u3: m, added to y4"),
    "K_x": ("y4: blended x, m", "u4: force along x, N (positive feedback: the sign is in P)"),
}


def si_filters(gp: GeneralizedPlant, filters) -> dict[str, StateSpace]:
    """SI state-space of each filter: the optimiser's scaling undone (factor on C and D)."""
    out = {}
    for name, flt in zip(("H_theta", "K_theta", "H_x", "K_x"), filters):
        raw = flt.ss().real()
        out[name] = raw.scaled(out_scale=gp.to_si[name])
    return out


def _pairs(roots) -> list[list[float]]:
    return [[float(np.real(r)), float(np.imag(r))] for r in roots]


def filter_record(name: str, sys: StateSpace, fs: float) -> dict:
    from .statespace import ss_to_zpk

    z, p, k = ss_to_zpk(sys)
    zd, pd, kd = scipy.signal.bilinear_zpk(z, p, k, fs)
    sos = scipy.signal.zpk2sos(zd, pd, kd)
    return {
        "input": IO[name][0],
        "output": IO[name][1],
        "order": int(sys.nstates),
        "zpk": {"zeros_rad_s": _pairs(z), "poles_rad_s": _pairs(p), "gain": float(k)},
        "ss": {"A": sys.A.tolist(), "B": sys.B.tolist(), "C": sys.C.tolist(), "D": sys.D.tolist()},
        "sos": sos.tolist(),
    }


def filters_document(gp: GeneralizedPlant, si: dict[str, StateSpace], fs: float) -> dict:
    from .engagement import engagement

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
        "engagement": engagement(gp.config, sos, fs),
    }


def foton_text(doc: dict, prefix: str = "ETISO") -> str:
    """LIGO foton filter file: one module per filter, one SOS stage each.

    Data lines hold ``gain a1 a2 b1 b2`` per section, with
    H(z) = gain * prod (1 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2).
    """
    names = [f"{prefix}_{n.upper()}" for n in doc["filters"]]
    lines = [f"# MODULES {' '.join(names)}", f"# SAMPLING RATE {int(round(doc['fs_hz']))}", "#"]
    for module, (name, rec) in zip(names, doc["filters"].items()):
        z = [complex(*r) / (2 * np.pi) for r in rec["zpk"]["zeros_rad_s"]]
        p = [complex(*r) / (2 * np.pi) for r in rec["zpk"]["poles_rad_s"]]
        fmt = lambda rs: ";".join(f"{-r.real:.10g}" + (f"+i*{-r.imag:.10g}" if r.imag else "") for r in rs)
        lines.append(f'# DESIGN {module} 0 zpk([{fmt(z)}],[{fmt(p)}],{rec["zpk"]["gain"]:.12g},"n")')
        gain, coefs = 1.0, []
        for b0, b1, b2, a0, a1, a2 in rec["sos"]:
            if b0 != 0:
                gain *= b0 / a0
                coefs.append((a1 / a0, a2 / a0, b1 / b0, b2 / b0))
            else:  # b0 = 0 cannot be written as gain * (1 + b1 z^-1 + b2 z^-2)
                raise ValueError(f"{name}: a second-order section with b0 = 0 has no foton form")
        n = len(coefs)
        first = " ".join(f"{c:.16e}" for c in coefs[0])
        lines.append(f"{module} 0 21 {n} 0 0 {name} {gain:.16e} {first}")
        for c in coefs[1:]:
            lines.append("    " + " ".join(f"{x:.16e}" for x in c))
    return "\n".join(lines) + "\n"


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
