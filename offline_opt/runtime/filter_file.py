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

import json
from pathlib import Path

import numpy as np

from offline_opt.errors import ConfigError

FORMAT = "et-isolation filters v1"
FILTER_ORDER = ("H_theta", "K_theta", "H_x", "K_x")
MAX_FILE_BYTES = 4 * 1024 * 1024
MAX_SECTIONS = 32  #: per filter: 64 states, far above any design here


def load_max_ramp_s(path) -> float | None:
    """``engagement.max_ramp_s`` of a filters.json (the export's bound on the gain ramp; None: no bound).

    Call after :func:`load_filters`, which validates the file (this key too).
    """
    return _max_ramp_s(Path(path), json.loads(Path(path).read_text()))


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
    """The four filters' second-order sections (n, 6), normalised to a0 = 1, validated."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the filter file ({exc.strerror})") from None
    if size > MAX_FILE_BYTES:
        raise ConfigError(f"{path}: {size} bytes, more than the {MAX_FILE_BYTES} a filter file may hold")
    try:
        doc = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: the top level must be an object")
    if doc.get("format") != FORMAT:
        raise ConfigError(f"{path}: format: expected {FORMAT!r}, got {doc.get('format')!r}")
    file_fs = doc.get("fs_hz")
    if not isinstance(file_fs, (int, float)) or not np.isfinite(file_fs) or abs(file_fs - fs) > 1e-9 * fs:
        raise ConfigError(f"{path}: fs_hz: the filters are discretised at {file_fs!r} Hz, the node runs at {fs:g} Hz "
                          f"(re-export with etiso optimize --fs {fs:g})")
    _max_ramp_s(path, doc)
    filters = doc.get("filters")
    if not isinstance(filters, dict):
        raise ConfigError(f"{path}: filters: missing or not an object")
    out = {}
    for name in FILTER_ORDER:
        key = f"filters.{name}.sos"
        rec = filters.get(name)
        if not isinstance(rec, dict) or "sos" not in rec:
            raise ConfigError(f"{path}: {key}: missing")
        try:
            sos = np.array(rec["sos"], dtype=float)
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
        out[name] = sos
    return out
