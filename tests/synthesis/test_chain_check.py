"""etiso optimize's check of a design behind the instrument chain: margins, the spread, its warnings."""
import dataclasses

import numpy as np
import pytest

from offline_opt.export.nominal import nominal_filters_document
from offline_opt.models.configuration import load_configuration

FS = 1024.0


def _with(cfg, **calibration):
    cal = dataclasses.replace(cfg.chain.calibration, **calibration)
    return dataclasses.replace(cfg, chain=dataclasses.replace(cfg.chain, calibration=cal))


@pytest.fixture(scope="module")
def nominal():
    cfg = load_configuration("omnisens_chain")
    return cfg, nominal_filters_document(cfg, FS)


def test_inside_the_spread_the_design_holds_and_outside_it_is_reported(nominal, capsys):
    """The nominal OmniSens design behind the chain: stable at every corner of the spread (±5 % gain, ±10 %
    corners) with the AA and AI filters' phase reported; an instrument 20 % off in gain is stable too, but
    lies outside the spread the design was checked across, and optimize says so, naming the key."""
    from offline_opt.optimize import instrument_chain_report

    cfg, doc = nominal
    report = instrument_chain_report(cfg, doc, FS)["chain"]
    assert report["unstable_poles"] == {"ideal": 0, "chain": 0}
    assert report["spread_stable"] and len(report["spread"]) == 4
    assert report["warnings"] == []
    for loop in ("x", "theta"):
        lost = report["phase_margin_lost"][loop]["converters_deg"]
        assert 0 < lost < 5, (loop, lost)  # two 2nd-order 300 Hz Butterworths at a crossing of 1-2 Hz
    off = instrument_chain_report(_with(cfg, gain_error=0.2), doc, FS)["chain"]
    assert any("chain.calibration.gain_error" in w and "spread_gain" in w for w in off["warnings"])
    assert "chain.calibration.gain_error" in capsys.readouterr().err


def test_a_design_the_chain_makes_unstable_is_not_exported(nominal):
    """Without its calibration the controller reads volts as metres (a gain of 1e6): the argument principle
    counts the unstable poles, and the report refuses the design."""
    from offline_opt.optimize import DesignRejected, instrument_chain_report
    from offline_opt.plant.sampled_graph import SampledGraph, design_structure

    cfg, doc = nominal
    sos = {k: np.array(v["sos"]) for k, v in doc["filters"].items()}
    unity = {k: np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]]) for k in doc["calibration"]}
    assert SampledGraph(cfg, sos, FS, design_structure(cfg, FS), unity).encirclements() > 0
    broken = dict(doc, calibration={k: dict(v, sos=unity[k].tolist()) for k, v in doc["calibration"].items()})
    with pytest.raises(DesignRejected, match="unstable behind the configured instrument chain"):
        instrument_chain_report(cfg, broken, FS)
