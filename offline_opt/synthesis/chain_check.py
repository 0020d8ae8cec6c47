"""A design against the instrument chain it will run behind: margins with and without it, and its spread.

The design plant holds the platform, the noises, one actuation delay and the AA and AI filters
(offline_opt.plant.genplant.converter_filters); the rig adds, per sensor input, the instrument's response, the
AA filter and the calibration filter that undoes the response, and on the commands the DAC's AI filter
(offline_opt.models.instruments).  :func:`chain_check` puts a design's sections
on the sampled graph model (:class:`offline_opt.plant.sampled_graph.SampledGraph`) three ways:

* ``ideal``: no chain (what the design assumed);
* ``converters``: the AA and AI filters alone (the responses and their calibrations exact), whose phase
  the issue asks for at each crossover;
* ``chain``: everything, the instruments as configured (their ``gain_error``, ``corner_error``).

Each loop's margins are its own, the other loop open (as offline_opt.synthesis.discrete reports them): the x
loop's gain is the force command's path to the platform's x and back through the x blend, the theta loop's
likewise.  Stability is counted on the whole two-loop graph by the argument principle
(:meth:`SampledGraph.encirclements`), for the configured instruments and at every corner of the
calibration spread (gain +-spread_gain, every corner frequency +-spread_corner).

Examples
--------
>>> # etiso optimize writes this as summary.json's "chain" when the configuration has chain.response: instrument
"""
from __future__ import annotations

import copy
import dataclasses
import itertools

import numpy as np


def _loop_gains(g, f):
    p = g.loop(f)
    return {"x": p.Gu[:, 0, 0] * p.My[:, 0, 0], "theta": p.Gu[:, 1, 1] * p.My[:, 1, 1]}


def _margins(g, f) -> dict:
    from .discrete import loop_margins

    out = {}
    for loop, L in _loop_gains(g, f).items():
        m = loop_margins(L, f)
        out[loop] = {"ugf_hz": m["ugf_hz"], "phase_margin_deg": m["phase_margin_deg"],
                     "gain_margin_db": m["gain_margin_db"]}
    return out


def _with_errors(cfg, gain_error: float, corner_error: float):
    cal = dataclasses.replace(cfg.chain.calibration, gain_error=gain_error, corner_error=corner_error)
    return dataclasses.replace(cfg, chain=dataclasses.replace(cfg.chain, calibration=cal))


def chain_check(cfg, sos: dict, fs: float, structure=None, calibration: dict | None = None) -> dict:
    """Margins (ideal, converters only, whole chain) and stability across the calibration spread.

    ``sos``: the four filters' sections; ``calibration``: the calibration filters' sections by input (the
    filter file's; default the design's own from cfg).  Requires ``cfg.chain.response: instrument``.
    """
    from offline_opt.models.instruments import ChainParams
    from offline_opt.plant.sampled_graph import SampledGraph

    if not cfg.chain.active:
        raise ValueError(f"{cfg.name}: chain.response is 'ideal': there is no chain to check")
    f = np.logspace(-3, np.log10(fs / 2) - 1e-3, 4000)
    ideal = SampledGraph(dataclasses.replace(cfg, chain=ChainParams()), sos, fs, structure)
    chain = SampledGraph(cfg, sos, fs, structure, calibration)
    converters = SampledGraph(cfg, sos, fs, structure, calibration)
    converters.chain = copy.deepcopy(converters.chain)
    for sec in converters.chain["inputs"].values():  # the response and its calibration cancel exactly
        sec["response"] = sec["calibration"] = None
    margins = {name: _margins(g, f) for name, g in (("ideal", ideal), ("converters", converters), ("chain", chain))}
    lost = {loop: {"converters_deg": margins["ideal"][loop]["phase_margin_deg"]
                   - margins["converters"][loop]["phase_margin_deg"],
                   "chain_deg": margins["ideal"][loop]["phase_margin_deg"] - margins["chain"][loop]["phase_margin_deg"]}
            for loop in ("x", "theta")}
    cal = cfg.chain.calibration
    spread = []
    for dg, dc in itertools.product((-cal.spread_gain, cal.spread_gain), (-cal.spread_corner, cal.spread_corner)):
        g = SampledGraph(_with_errors(cfg, dg, dc), sos, fs, structure, calibration)
        spread.append({"gain_error": dg, "corner_error": dc, "unstable_poles": g.encirclements(),
                       "margins": _margins(g, f)})
    unstable = {"ideal": ideal.encirclements(), "chain": chain.encirclements()}
    worst_pm = min(c["margins"][loop]["phase_margin_deg"] for c in spread for loop in ("x", "theta"))
    return {
        "margins": margins,
        "phase_margin_lost": lost,
        "unstable_poles": unstable,
        "spread": spread,
        "spread_stable": all(c["unstable_poles"] == 0 for c in spread),
        "spread_worst_phase_margin_deg": worst_pm,
        "note": "each loop's margins with the other loop open, on the sampled graph model; stability by the "
                "argument principle on the whole graph (offline_opt.synthesis.chain_check)",
    }
