"""Measured self-noise files: the ``noise_<source>.json`` that ``etiso huddle`` writes and a configuration names.

A file is JSON with ``freq_hz`` (ascending, positive) and ``asd`` (the self-noise ASD in the source's unit per
sqrt(Hz), positive), and optionally ``unit`` and ``source`` (a line saying how it was measured).

Examples
--------
>>> import json, tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "noise.json"
>>> _ = path.write_text(json.dumps({"freq_hz": [0.1, 1.0], "asd": [2.0e-9, 1.0e-10]}))
>>> f, asd = read_noise_file(path)
>>> f.tolist(), asd.tolist()
([0.1, 1.0], [2e-09, 1e-10])
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def read_noise_file(path, where: str = "") -> tuple[np.ndarray, np.ndarray]:
    """(freq_hz, asd) of a ``noise_<source>.json`` that etiso huddle wrote, checked; errors name the file."""
    from offline_opt.config import read_json_table, require_asd_table

    path = Path(path)
    f, a = read_json_table(path, "asd", "etiso huddle", where=where)
    require_asd_table(str(path), "", "freq_hz", "asd", tuple(f), tuple(a))
    return f, a
