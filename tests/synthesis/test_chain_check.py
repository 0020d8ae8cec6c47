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


def test_the_design_plant_holds_the_chains_aa_and_ai_filters():
    """On the design plant of a chain configuration the actuators are behind the AA and AI filters: two
    2nd-order Butterworths at 300 Hz, 1 / (1 - r^2 + j sqrt(2) r) each with r = f / f_c (Butterworth 1930),
    in series with the delay on every actuator path; a configuration without the chain has the same plant to
    the bit, and so the same designs."""
    from offline_opt.plant.genplant import build_generalized_plant, converter_filters, design_plants

    chained, base = load_configuration("omnisens_chain"), load_configuration("omnisens")
    assert (chained.chain.adc.aa_hz, chained.chain.dac.ai_hz, chained.chain.adc.aa_order) == (300.0, 300.0, 2)
    f = np.array([0.1, 1.0, 23.0, 300.0, 1000.0])
    r = f / 300.0
    closed_form = (1.0 / (1.0 - r**2 + 1j * np.sqrt(2.0) * r)) ** 2
    assert np.allclose(converter_filters(chained).freqresp(f)[0, 0], closed_form, rtol=1e-10, atol=0)
    with_chain, _ = design_plants(chained, FS)
    without, physical = design_plants(base, FS)
    for block in ("p_x", "p_theta"):
        ratio = with_chain.blocks[block].freqresp(f)[0, 0] / without.blocks[block].freqresp(f)[0, 0]
        assert np.allclose(ratio, closed_form, rtol=1e-8), block
    coupled = with_chain.blocks["p_coupled"].freqresp(f) / without.blocks["p_coupled"].freqresp(f)
    assert np.allclose(coupled, closed_form[None, None, :], rtol=1e-8)
    again = build_generalized_plant(base, fits=without.fits, actuation_delay_s=base.synthesis.delay_samples / FS,
                                    converters=True)
    for name in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(again.ss, name), getattr(without.ss, name))
    off = dataclasses.replace(chained, chain=dataclasses.replace(
        chained.chain, adc=dataclasses.replace(chained.chain.adc, enabled=False),
        dac=dataclasses.replace(chained.chain.dac, enabled=False)))
    assert converter_filters(off) is None
