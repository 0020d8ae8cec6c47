"""The instrument chain's transfer functions against their closed forms, and the calibration that undoes them."""
import dataclasses

import numpy as np
import pytest
import scipy.signal

from offline_opt.config import ConfigError
from offline_opt.models import instruments as ins
from offline_opt.models.configuration import load_configuration
from offline_opt.runtime.filter_file import CALIBRATED_INPUTS

FS = 1024.0


def _chained(name, **calibration):
    cfg = load_configuration(name)
    chain = ins.ChainParams(response="instrument",
                            calibration=dataclasses.replace(ins.CalibrationParams(), **calibration))
    return dataclasses.replace(cfg, chain=chain)


def test_the_t360_is_a_velocity_seismometer_with_its_360_s_corner():
    """V = S s V_n(s) x with V_n = s^2 / (s^2 + 2 zeta w0 s + w0^2) HF(s) (Nanometrics' response form): flat in
    velocity at S between the corner and the high-frequency poles, -3 dB at the Butterworth corner, and
    falling as w^3 / w0^2 in velocity below it."""
    p = ins.T360Response()
    r = ins.t360_response(p)
    w0 = 2 * np.pi / 360.0
    for f in (0.1, 0.5):
        assert abs(r.at([f])[0]) / (2 * np.pi * f) == pytest.approx(p.sensitivity_v_s_m, rel=0.01)
    f0 = 1 / 360.0
    assert abs(r.at([f0])[0]) / (2 * np.pi * f0) == pytest.approx(p.sensitivity_v_s_m / np.sqrt(2), rel=1e-3)
    f = 1e-4
    w = 2 * np.pi * f
    assert abs(r.at([f])[0]) == pytest.approx(p.sensitivity_v_s_m * w**3 / w0**2, rel=0.01)
    # the high-frequency set normalised to 1 at DC: its own closed form at 20 Hz
    s = 2j * np.pi * 20.0
    zeros = np.array([-91.66, -160.1, -3207.0])
    poles = np.array([-126.7, -192 + 259.1j, -192 - 259.1j, -557.7 + 1143j, -557.7 - 1143j])
    hf = np.prod(s - zeros) / np.prod(s - poles) * np.prod(-poles) / np.prod(-zeros)
    lp = s**2 / (s**2 + 2 * 0.707 * w0 * s + w0**2)
    assert r.at([20.0])[0] == pytest.approx(p.sensitivity_v_s_m * s * lp * hf, rel=1e-9)


@pytest.mark.parametrize("name", ["omnisens", "brs_t360"])
def test_the_readouts_closed_forms(name):
    """HoQI: k / (1 + s / w_h), -3 dB at the bandwidth.  OmniSens x: the reference mass against its cage,
    k s^2 / (s^2 + w_p s / Q + w_p^2) with w_p^2 = g / p_l (the paper's Appendix A, 1 - x_m/x_t, damped to
    mode_q): Q at the pendulum mode, 1 well above it.  BRS: -2 arm k s^2 / (s^2 + w_b s / Q + w_b^2), the
    beam against the platform: -1 in units of 2 arm k above its resonance, Q_flexure at it."""
    cfg = _chained(name)
    k, bw = cfg.chain.readout_v_per_m, cfg.chain.readout_bandwidth_hz
    hoqi = ins.channel_response(cfg, "x_disp")
    assert abs(hoqi.at([bw])[0]) == pytest.approx(k / np.sqrt(2), rel=1e-12)
    lever = cfg.sensors.displacement_lever_arm_m
    assert abs(ins.channel_response(cfg, "theta_disp").at([1.0])[0]) == pytest.approx(k * lever, rel=1e-6)
    readout = lambda f: 1 / (1 + 1j * np.asarray(f) / bw)
    if name == "omnisens":
        rm = cfg.sensors.reference_mass
        fp = np.sqrt(rm.g / rm.p_l) / (2 * np.pi)
        r = ins.channel_response(cfg, "x_inertial")
        assert abs(r.at([fp])[0] / readout(fp)) == pytest.approx(k * rm.mode_q, rel=1e-9)
        assert abs(r.at([200.0])[0] / readout(200.0)) == pytest.approx(k, rel=1e-4)
        theta = ins.channel_response(cfg, "theta_inertial")
        assert theta.at([0.01])[0] / readout(0.01) == pytest.approx(-2 * rm.p_r * k, rel=1e-9)
    else:
        brs = cfg.sensors.brs
        fb = 1 / brs.period_s
        r = ins.channel_response(cfg, "theta_inertial")
        unit = 2 * brs.arm_m * k
        assert abs(r.at([fb])[0] / readout(fb)) == pytest.approx(unit * brs.q_flexure, rel=1e-9)
        assert (r.at([5.0])[0] / readout(5.0)).real == pytest.approx(-unit, rel=1e-4)
        assert r.unit_in == "rad" and r.unit_out == "V"


@pytest.mark.parametrize("name", ["omnisens", "brs_t360"])
def test_calibration_times_response_is_one_within_a_tenth_of_a_db_over_the_band(name):
    """Continuous and at the node's rate (both by the bilinear transform), over the design band."""
    cfg = _chained(name)
    f = np.logspace(np.log10(cfg.fit.band_hz[0]), np.log10(cfg.fit.band_hz[1]), 2000)
    for ch in CALIBRATED_INPUTS:
        r = ins.channel_response(cfg, ch)
        c = ins.channel_calibration(cfg, ch)
        assert np.max(np.abs(20 * np.log10(np.abs(r.at(f) * c.at(f))))) < 0.1, ch
        rd = scipy.signal.sosfreqz(r.sos(FS), worN=f, fs=FS)[1]
        cd = scipy.signal.sosfreqz(c.sos(FS), worN=f, fs=FS)[1]
        assert np.max(np.abs(20 * np.log10(np.abs(rd * cd)))) < 0.1, ch
        assert np.all(np.abs(scipy.signal.sos2zpk(c.sos(FS))[1]) < 1), ch  # stable
        assert len(c.zeros) <= len(c.poles), ch  # proper


def test_an_instrument_off_its_calibration_shows_the_error():
    """gain_error scales the actual instrument; the calibration keeps the nominal one: C R = 1.05 in band."""
    cfg = _chained("brs_t360", gain_error=0.05)
    for ch in CALIBRATED_INPUTS:
        actual = ins.channel_response(cfg, ch, actual=True)
        c = ins.channel_calibration(cfg, ch)
        assert abs(actual.at([1.0])[0] * c.at([1.0])[0]) == pytest.approx(1.05, rel=2e-3), ch
    corner = _chained("brs_t360", corner_error=0.1)
    r = ins.channel_response(corner, "x_inertial")
    assert abs(r.at([1.1 / 360.0])[0]) / (2 * np.pi * 1.1 / 360.0) == pytest.approx(2000.0 / np.sqrt(2), rel=2e-3)


def test_butterworth_and_quantisation_closed_forms():
    """A Butterworth's -3 dB at its corner and its second-order phase -atan(sqrt(2) u / (1 - u^2)); rounding
    to q is white with variance q^2/12 (Widrow), one-sided ASD q / sqrt(6 fs), here against a measured one."""
    b = ins.butterworth(2, 300.0)
    assert abs(b.at([300.0])[0]) == pytest.approx(1 / np.sqrt(2), rel=1e-12)
    u = 30.0 / 300.0
    assert np.angle(b.at([30.0])[0]) == pytest.approx(-np.arctan(np.sqrt(2) * u / (1 - u * u)), rel=1e-9)
    q = ins.quantum(16, 10.0)
    assert q == pytest.approx(20.0 / 65536)
    x = np.random.default_rng(0).normal(0.0, 0.3, 2**18)
    err = np.floor(x / q + 0.5) * q - x
    f, p = scipy.signal.welch(err, fs=FS, nperseg=4096)
    assert np.sqrt(np.median(p[1:-1])) == pytest.approx(ins.quantisation_asd(16, 10.0, FS, dithered=False), rel=0.05)


def test_the_chain_section_is_checked_and_ideal_by_default(tmp_path):
    from offline_opt.models.emulation import command_dacs, sensor_chain

    cfg = load_configuration("omnisens")
    assert cfg.chain.response == "ideal" and not cfg.chain.active
    assert sensor_chain(cfg, "hoqi", ("x", "theta"), FS) is None and command_dacs(cfg, FS) is None
    text = open(cfg.path).read()
    for extra, named in (("chain:\n  response: instrument\n  adc:\n    bits: 40\n    sources:\n      bits: \"assumed: a test\"\n",
                          "chain.adc.bits"),
                         ("chain:\n  response: instrument\n  wiring: 1.0\n", "chain.wiring"),
                         ("chain:\n  response: real\n", "chain.response"),
                         ("chain:\n  response: instrument\n  readout_v_per_m: 2.0e+5\n", "chain.sources.readout_v_per_m")):
        p = tmp_path / "c.yaml"
        p.write_text(text + extra)
        with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
            load_configuration(str(p))
    p.write_text(text + "chain:\n  response: instrument\n")
    chained = load_configuration(str(p))
    assert chained.chain.active
    em = sensor_chain(chained, "omnisens", ("x", "theta"), FS)
    assert em.units == ("V", "V") and len(command_dacs(chained, FS)) == 2
