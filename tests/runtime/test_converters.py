"""The chain's runtime pieces against scipy: converters, instrument responses, the controller's calibration."""
import dataclasses

import numpy as np
import pytest
import scipy.signal

from offline_opt.models import instruments as ins
from offline_opt.models.configuration import load_configuration
from offline_opt.models.emulation import command_dacs, sensor_chain
from offline_opt.runtime.controller_core import ControllerCore
from offline_opt.runtime.converters import Adc, Dac

FS = 1024.0


def _chained(name="brs_t360", **adc):
    cfg = load_configuration(name)
    chain = ins.ChainParams(response="instrument", adc=dataclasses.replace(ins.AdcParams(), **adc))
    return dataclasses.replace(cfg, chain=chain)


def test_the_adc_filters_clips_counts_and_rounds():
    aa = ins.butterworth(2, 300.0).sos(FS)
    x = np.random.default_rng(1).normal(0.0, 1.0, 4096) * 0.7
    adc = Adc(aa, quantum=2.0**-10, range_v=1.0)
    got = np.array([adc.convert(v) for v in x])
    filtered = scipy.signal.sosfilt(aa, x)
    ref = np.round(np.clip(filtered, -1.0, 1.0) / 2.0**-10) * 2.0**-10
    assert np.max(np.abs(got - ref)) <= 1e-15
    assert adc.clipped == int(np.sum(np.abs(filtered) > 1.0)) > 0
    assert set(np.unique(np.round(got / 2.0**-10, 9) % 1)) == {0.0}  # every reading on the grid


def test_the_dac_drives_rounds_filters_and_gives_back_si():
    ai = ins.butterworth(2, 300.0).sos(FS)
    dac = Dac(quantum=1e-3, range_v=10.0, unit_per_v=100.0, ai_sos=ai)
    u = np.concatenate([np.full(100, 250.0), np.full(100, 5000.0)])  # 2.5 V, then beyond the range
    got = np.array([dac.convert(v) for v in u])
    ref = scipy.signal.sosfilt(ai, np.round(np.clip(u / 100.0, -10, 10) / 1e-3) * 1e-3) * 100.0
    assert np.allclose(got, ref, rtol=0, atol=1e-9) and dac.clipped == 100


def test_the_sensor_chain_is_the_response_then_the_dithered_adc():
    """The reading is the response and the AA filter (scipy), rounded under a +-1 step TPDF dither: within 1.5
    steps of it, on the step grid, the error white of variance q^2/4 (Lipshitz et al. 1992) and seeded."""
    cfg = _chained(bits=16)
    chain = sensor_chain(cfg, "t360", ("x",), FS, seed=5)
    x = np.cumsum(np.random.default_rng(2).normal(0.0, 1e-9, 2**15))  # a random walk in metres
    got = np.array([chain.convert((v,))[0] for v in x])
    r = ins.channel_response(cfg, "x_inertial")
    volts = scipy.signal.sosfilt(ins.butterworth(2, 300.0).sos(FS), scipy.signal.sosfilt(r.sos(FS), x))
    q = ins.quantum(16, 20.0)
    err = got - volts
    assert np.max(np.abs(err)) <= 1.5 * q
    assert np.allclose(got / q, np.round(got / q), atol=1e-6)
    assert np.std(err) == pytest.approx(q / 2, rel=0.03)
    f, p = scipy.signal.welch(err, fs=FS, nperseg=1024)
    assert np.sqrt(np.median(p[1:-1])) == pytest.approx(ins.quantisation_asd(16, 20.0, FS), rel=0.1)
    again = sensor_chain(cfg, "t360", ("x",), FS, seed=5)
    assert [again.convert((v,))[0] for v in x[:100]] == list(got[:100])
    assert chain.units == ("V",)


def _unity(**kw):
    unity = np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
    return ControllerCore({n: unity for n in ("H_theta", "K_theta", "H_x", "K_x")}, fs=FS, ramp_s=0.0,
                          force_limit_n=1e30, torque_limit_nm=1e30, **kw)


def test_the_controller_runs_each_input_through_its_calibration_before_the_blend():
    """With unity filters and H = 1 the force is -x_inertial and the torque -theta_inertial (the sign in P):
    each the calibration filter of its input applied to the volts, as scipy computes it."""
    cfg = _chained()
    cal = {ch: ins.channel_calibration(cfg, ch).sos(FS)
           for ch in ("x_disp", "theta_disp", "x_inertial", "theta_inertial")}
    core = _unity(input_sos=cal)
    core.activate()
    v = np.random.default_rng(3).normal(0.0, 1e-3, (2048, 4))
    out = np.array([core.update(tuple(row)) for row in v])
    assert np.allclose(out[:, 0], -scipy.signal.sosfilt(cal["x_inertial"], v[:, 2]), rtol=1e-12, atol=1e-18)
    assert np.allclose(out[:, 1], -scipy.signal.sosfilt(cal["theta_inertial"], v[:, 3]), rtol=1e-12, atol=1e-18)


def test_the_calibration_runs_through_inactivity_and_the_safe_state_and_skips_bad_samples():
    """The calibration conditions the signal: no transition resets it, and a non-finite sample leaves it as
    it was.  Its output after all that equals scipy's on the finite samples alone."""
    lowpass = scipy.signal.butter(2, 0.01, output="sos")
    cal = {ch: lowpass for ch in ("x_disp", "theta_disp", "x_inertial", "theta_inertial")}
    core = _unity(input_sos=cal, stale_limit=3)
    rng = np.random.default_rng(4)
    v = rng.normal(0.0, 1.0, (600, 4))
    finite = []
    for k, row in enumerate(v):
        if k == 100:
            core.activate()
        if k in range(300, 306):  # six bad samples: the safe state (stale_limit 3), then back
            core.update((float("nan"),) * 4)
            continue
        if k == 400:
            safe_entries = core.counters.safe_entries  # activate() starts the counters again
            core.deactivate()
        if k == 450:
            core.activate()
        out = core.update(tuple(row))
        finite.append(row)
    finite = np.array(finite)
    ref = -scipy.signal.sosfilt(lowpass, finite[:, 2])
    assert out[0] == pytest.approx(ref[-1], rel=1e-12)
    assert safe_entries == 1


def test_an_ideal_chain_adds_nothing():
    cfg = load_configuration("omnisens")
    assert sensor_chain(cfg, "omnisens", ("x", "theta"), FS) is None and command_dacs(cfg, FS) is None
    core = _unity()
    assert core.input_filters is None


def test_the_filter_file_carries_the_calibration_and_the_foton_file_has_it(tmp_path):
    """etiso optimize's export of a chain configuration: per input its calibration filter (the inverse of
    the nominal response, at the node's rate) and the unit it reads; foton gets a module of each; a file whose
    calibration lacks an input or reads no unit is refused, naming the key."""
    import json

    from offline_opt.config import ConfigError
    from offline_opt.export.design_files import calibration_section
    from offline_opt.export.foton import foton_text
    from offline_opt.runtime.filter_file import CALIBRATED_INPUTS, FORMAT, read_filter_file

    cfg = load_configuration("brs_t360_chain")
    section = calibration_section(cfg, FS)["calibration"]
    assert calibration_section(load_configuration("brs_t360"), FS) == {}
    unity = [[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]]
    doc = {"format": FORMAT, "fs_hz": FS, "config": cfg.name, "calibration": section,
           "filters": {n: {"sos": unity, "zpk": {"zeros_rad_s": [], "poles_rad_s": [], "gain": 1.0}}
                       for n in ("H_theta", "K_theta", "H_x", "K_x")}}
    path = tmp_path / "filters.json"
    path.write_text(json.dumps(doc))
    design = read_filter_file(path, FS)
    assert design.input_units == {ch: "V" for ch in CALIBRATED_INPUTS}
    r = ins.channel_response(cfg, "x_inertial", actual=False)
    f = np.array([0.1, 1.0, 10.0])
    cal = scipy.signal.sosfreqz(design.calibration["x_inertial"], worN=f, fs=FS)[1]
    resp = scipy.signal.sosfreqz(r.sos(FS), worN=f, fs=FS)[1]
    assert np.allclose(np.abs(cal * resp), 1.0, atol=0.01)
    text = foton_text(doc)
    assert "ETISO_CAL_X_INERTIAL" in text.splitlines()[0] and text.count("# DESIGN ETISO_CAL_") == 4
    for broken, key in ((lambda d: d["calibration"].pop("theta_disp"), "calibration.theta_disp"),
                        (lambda d: d["calibration"]["x_disp"].pop("unit_in"), "calibration.x_disp.unit_in"),
                        (lambda d: d["calibration"].update(wind={}), "calibration.wind")):
        bad = json.loads(json.dumps(doc))
        broken(bad)
        path.write_text(json.dumps(bad))
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            read_filter_file(path, FS)
