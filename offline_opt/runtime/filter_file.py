"""Read and validate ``filters.json`` (the optimiser's export) for a real-time controller.

A controller must be able to trust what it loads: the file is parsed as JSON
only, its size and every filter's number of sections are capped (so a file
cannot make the hot path run unbounded work), the sample rate must match
the node's, every coefficient must be finite and every section stable
(denominator roots inside the unit circle).  Errors name the file and the
key.

Examples
--------
>>> import json, tempfile, pathlib
>>> doc = {"format": "et-isolation filters v1", "fs_hz": 1024.0, "filters": {
...     n: {"sos": [[1.0, 0.0, 0.0, 1.0, -0.5, 0.0]]} for n in FILTER_ORDER}}
>>> p = pathlib.Path(tempfile.mkdtemp()) / "filters.json"
>>> _ = p.write_text(json.dumps(doc))
>>> sorted(load_filters(p, fs=1024.0))
['H_theta', 'H_x', 'K_theta', 'K_x']
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from offline_opt.errors import ConfigError

FORMAT = "et-isolation filters v1"
FILTER_ORDER = ("H_theta", "K_theta", "H_x", "K_x")
MAX_FILE_BYTES = 4 * 1024 * 1024
MAX_SECTIONS = 32  #: per filter: 64 states, far above any design here


@dataclasses.dataclass(frozen=True)
class Structure:
    """How the controller's outputs and inputs are combined around the filters (the design's structure).

    ``actuation``: [F_x, tau_y] = actuation [x command, theta command] (SI; the identity, or the ISI's static
    Cartesian basis).  ``tilt_sos``: the tilt coupling T's sections when the horizontal inertial sensor is
    corrected as x_in - T theta_in before the blend (None: not).
    """

    actuation: tuple = ((1.0, 0.0), (0.0, 1.0))
    tilt_sos: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class FilterFile:
    """A validated filters.json: the four filters' sections, the engagement bound, the structure, whose design."""

    sos: dict
    max_ramp_s: float | None
    structure: Structure
    config: str  #: the configuration the design was made for ("" if the file does not say)
    #: the calibration filters of the inputs (x_disp, theta_disp, x_inertial, theta_inertial: their sections),
    #: with the unit each expects (``input_units``); None: the inputs come in SI (an ideal chain)
    calibration: dict | None = None
    input_units: dict | None = None


def _reject_constant(name: str):
    raise ValueError(f"{name} is not JSON (RFC 8259)")


def read_filter_file(path, fs: float) -> FilterFile:
    """Read and validate a filters.json once: everything the controller needs from it."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the filter file ({exc.strerror})") from None
    if not path.is_file():
        raise ConfigError(f"{path}: not a file")
    if size > MAX_FILE_BYTES:
        raise ConfigError(f"{path}: {size} bytes, more than the {MAX_FILE_BYTES} a filter file may hold")
    try:
        doc = json.loads(path.read_text(), parse_constant=_reject_constant)
    except (UnicodeDecodeError, json.JSONDecodeError, ValueError) as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: the top level must be an object")
    if doc.get("format") != FORMAT:
        raise ConfigError(f"{path}: format: expected {FORMAT!r}, got {doc.get('format')!r}")
    file_fs = doc.get("fs_hz")
    if isinstance(file_fs, bool) or not isinstance(file_fs, (int, float)) or not np.isfinite(file_fs) \
            or abs(file_fs - fs) > 1e-9 * fs:
        raise ConfigError(f"{path}: fs_hz: the filters are discretised at {file_fs!r} Hz, the node runs at {fs:g} Hz "
                          f"(re-export with etiso optimize --fs {fs:g})")
    config = doc.get("config", "")
    if not isinstance(config, str):
        raise ConfigError(f"{path}: config: expected the configuration's name, got {config!r}")
    filters = doc.get("filters")
    if not isinstance(filters, dict):
        raise ConfigError(f"{path}: filters: missing or not an object")
    sos = {name: _sections(path, f"filters.{name}.sos", (filters.get(name) or {}).get("sos")
                           if isinstance(filters.get(name), dict) else None) for name in FILTER_ORDER}
    calibration, units = _calibration(path, doc)
    return FilterFile(sos, _max_ramp_s(path, doc), _structure(path, doc), config, calibration, units)


CALIBRATED_INPUTS = ("x_disp", "theta_disp", "x_inertial", "theta_inertial")


def _calibration(path: Path, doc: dict):
    """The ``calibration`` section: per input, its filter's sections and the unit it reads (None: absent)."""
    cal = doc.get("calibration")
    if cal is None:
        return None, None
    if not isinstance(cal, dict):
        raise ConfigError(f"{path}: calibration: expected an object of the four inputs")
    sos, units = {}, {}
    for name in CALIBRATED_INPUTS:
        rec = cal.get(name)
        if not isinstance(rec, dict):
            raise ConfigError(f"{path}: calibration.{name}: missing (every input needs its calibration filter)")
        sos[name] = _sections(path, f"calibration.{name}.sos", rec.get("sos"))
        unit = rec.get("unit_in")
        if not isinstance(unit, str) or not unit:
            raise ConfigError(f"{path}: calibration.{name}.unit_in: expected the unit the filter reads, e.g. 'V'")
        units[name] = unit
    extra = sorted(set(cal) - set(CALIBRATED_INPUTS))
    if extra:
        raise ConfigError(f"{path}: calibration.{extra[0]}: unknown input (allowed: {', '.join(CALIBRATED_INPUTS)})")
    return sos, units


def _sections(path: Path, key: str, value) -> np.ndarray:
    """Second-order sections (n, 6) normalised to a0 = 1: finite, capped, every section stable."""
    if value is None:
        raise ConfigError(f"{path}: {key}: missing")
    try:
        sos = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: {key}: not a list of numbers") from None
    if sos.ndim != 2 or sos.shape[1] != 6 or sos.shape[0] < 1:
        raise ConfigError(f"{path}: {key}: expected rows of 6 coefficients [b0 b1 b2 a0 a1 a2], got shape {sos.shape}")
    if sos.shape[0] > MAX_SECTIONS:
        raise ConfigError(f"{path}: {key}: {sos.shape[0]} sections, more than the cap of {MAX_SECTIONS}")
    if not np.all(np.isfinite(sos)):
        raise ConfigError(f"{path}: {key}: non-finite coefficient")
    if np.any(sos[:, 3] == 0):
        raise ConfigError(f"{path}: {key}: a0 = 0")
    sos = sos / sos[:, 3:4]
    for i, (_, _, _, a0, a1, a2) in enumerate(sos):
        roots = np.roots([a0, a1, a2])
        if roots.size and np.max(np.abs(roots)) >= 1.0:
            raise ConfigError(f"{path}: {key}[{i}]: unstable section (pole radius {np.max(np.abs(roots)):.6f})")
    return sos


def _structure(path: Path, doc: dict) -> Structure:
    st = doc.get("structure")
    if st is None:  # a file written before the structure options: the identity, no subtraction
        return Structure()
    if not isinstance(st, dict):
        raise ConfigError(f"{path}: structure: expected an object")
    try:
        m = np.array(st.get("actuation_matrix", [[1.0, 0.0], [0.0, 1.0]]), dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: structure.actuation_matrix: not a 2x2 matrix of numbers") from None
    if m.shape != (2, 2) or not np.all(np.isfinite(m)) or abs(np.linalg.det(m)) < 1e-9:
        raise ConfigError(f"{path}: structure.actuation_matrix: expected a finite, invertible 2x2 matrix, got {m.tolist()}")
    tilt = st.get("tilt_subtraction_sos")
    tilt_sos = None if tilt is None else _sections(path, "structure.tilt_subtraction_sos", tilt)
    return Structure(tuple(map(tuple, m.tolist())), tilt_sos)


def load_max_ramp_s(path) -> float | None:
    """``engagement.max_ramp_s`` of a filters.json (the export's bound on the gain ramp; None: no bound).

    Call after :func:`load_filters`, which validates the file (this key too).
    """
    return _max_ramp_s(Path(path), json.loads(Path(path).read_text(), parse_constant=_reject_constant))


def _max_ramp_s(path: Path, doc: dict) -> float | None:
    eng = doc.get("engagement")
    if eng is None:
        return None
    value = eng.get("max_ramp_s") if isinstance(eng, dict) else "?"
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
        raise ConfigError(f"{path}: engagement.max_ramp_s: must be a positive number or null, got {value!r}")
    return float(value)


def load_filters(path, fs: float) -> dict[str, np.ndarray]:
    """The four filters' second-order sections (n, 6), normalised to a0 = 1, validated (:func:`read_filter_file`)."""
    return read_filter_file(path, fs).sos

