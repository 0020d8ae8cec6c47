"""A design's tunable parameters as a file: the warm start that ``etiso optimize`` polishes first.

``etiso optimize`` writes the best start's filters (their modal structure and parameters, in P's units) as
``start.json`` beside ``filters.json``; ``--start FILE`` begins start 0 from such a file, and for the
shipped configurations start 0 begins from ``offline_opt/configs/starts/<name>.json`` (a 30-start design
on the same configuration).  It is a start, not a result: it is optimised again and checked exactly, like
every other start, on this machine's arithmetic.  Why: on the rugged landscape of this problem 4 random
starts reach basins a factor 4 apart (the in-band cost, OmniSens, seeds 0-2), while SLSQP from one given
start ends at the same design under every OpenBLAS kernel tried; so a run that polishes a known good
start finds the good basin on any machine, and the random starts look for a better one
(docs/optimiser.md, "The search").

Examples
--------
>>> import numpy as np
>>> from offline_opt.synthesis.tunable import TunableFilter
>>> k = TunableFilter.from_zpk("K", [-1.0], [-2.0, -30.0], 5.0)
>>> back = filters_from_document(start_document([k, k, k, k], "demo", {"K_x": 2}, "a test"))[0]
>>> back.kind, back.order, bool(np.array_equal(back.params, k.params))
('K', 2, True)
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from offline_opt.errors import ConfigError
from .objective import FILTER_NAMES
from .tunable import TunableFilter

SHIPPED_DIR = Path(__file__).resolve().parents[1] / "configs" / "starts"
FORMAT = "et-isolation warm start 1"


def start_document(filters, config: str, orders: dict, source: str, h2_cost: float | None = None) -> dict:
    """The JSON document of a design's filters (contract order, objective.FILTER_NAMES); ``h2_cost``: the in-band
    cost the run that wrote it scored (a reference for the tests of the search, never read by the optimiser)."""
    return {"format": FORMAT, "config": config, "orders": dict(orders), "source": source, "h2_cost": h2_cost,
            "filters": {name: {"kind": f.kind, "n_real": f.n_real, "n_pairs": f.n_pairs, "kappa": f.kappa,
                               "params": [float(v) for v in f.params]} for name, f in zip(FILTER_NAMES, filters)}}


def filters_from_document(doc: dict, where: str = "start") -> list[TunableFilter]:
    """The filters of a :func:`start_document`; a ConfigError naming ``where`` and the key if it is malformed."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ConfigError(f"{where}: format: expected {FORMAT!r}")
    out = []
    for name in FILTER_NAMES:
        entry = doc.get("filters", {}).get(name)
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: filters.{name}: missing")
        try:
            flt = TunableFilter(str(entry["kind"]), int(entry["n_real"]), int(entry["n_pairs"]), float(entry["kappa"]),
                                np.array(entry["params"], dtype=float))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: filters.{name}: {exc}") from None
        if flt.params.size != flt.n_params or not np.all(np.isfinite(flt.params)) or flt.kind not in ("H", "K"):
            raise ConfigError(f"{where}: filters.{name}: {flt.params.size} finite parameters of kind H or K expected, "
                              f"{flt.n_params} for its structure")
        out.append(flt)
    return out


def load_start(path) -> list[TunableFilter]:
    """Read a warm-start file (a ConfigError naming the file when it cannot be used)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read a warm start: {exc}") from None
    return filters_from_document(doc, str(path))


def shipped_reference_cost(config_name: str) -> float:
    """The in-band cost recorded with a shipped warm start (what the tests hold a run of the search to)."""
    return float(json.loads((SHIPPED_DIR / f"{config_name}.json").read_text())["h2_cost"])


def shipped_start(config_name: str, orders) -> list[TunableFilter] | None:
    """The shipped warm start of a configuration, if there is one with these orders (None otherwise)."""
    path = SHIPPED_DIR / f"{config_name}.json"
    if not path.exists():
        return None
    filters = load_start(path)
    if [f.order for f in filters] != orders.in_contract_order():
        return None
    return filters
