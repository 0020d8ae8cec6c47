"""The low-frequency rule: closed over open loop in 1/3-octave bands below the design band (issue 26).

Its open loop is the platform's own: P's x ground carries the paper's lambda_x (a boost of 10 below 0.05 Hz,
a weight of the cost), which the rule must not compare against.
"""
import dataclasses

import numpy as np
import pytest

from conftest import plant_for
from offline_opt.errors import ConfigError
from offline_opt.synthesis.multistart import design_grid
from offline_opt.synthesis.objective import Constraints, DesignProblem
from offline_opt.synthesis.warm_start import shipped_start
from offline_opt.synthesis.multistart import Orders


def _problem(name="brs_t360", ratio=2.0):
    gp = plant_for(name)
    cons = dataclasses.replace(Constraints.of(gp.config.synthesis, fs=1024.0), lf_ratio=ratio)
    orders = Orders(**dataclasses.asdict(gp.config.synthesis.orders))
    return DesignProblem(gp, shipped_start(name, orders), gp.config.synthesis.gamma_theta, f_grid=design_grid(), constraints=cons)


def test_its_bands_are_the_third_octaves_from_1_to_10_mhz():
    prob = _problem()
    f, P, B = prob.rule_grid("lf")
    bands = prob.constraints.rule_bands("lf")
    assert len(bands) == 9 and bands[0][0] == 1.0e-3 and bands[-1][1] <= 1.0e-2
    assert B.shape == (9, f.size) and np.all(f >= 1.0e-3) and np.all(f < 1.0e-2)
    assert np.all((B > 0).sum(axis=0) == 1)  # every point in one band, each band holds points
    assert np.all((B > 0).sum(axis=1) >= 3)


def test_its_open_loop_is_the_ground_without_lambda_x():
    """P_rule = P with the x ground's column divided by lambda_x = (s + 2 pi f_z) / (s + 2 pi f_p); the
    other columns untouched."""
    prob = _problem()
    f, P, _B = prob.rule_grid("lf")
    w = prob.gp.config.weights
    s = 2j * np.pi * f
    lam = (s + 2 * np.pi * w.lambda_zero_hz) / (s + 2 * np.pi * w.lambda_pole_hz)
    full = np.moveaxis(prob.gp.freqresp(f), -1, 0)
    x_dist = prob.gp.inputs.index("w_x_dist")
    assert np.allclose(P[:, :, x_dist] * lam[:, None], full[:, :, x_dist], rtol=1e-9, atol=0)
    others = [j for j in range(full.shape[2]) if j != x_dist]
    assert np.array_equal(P[:, :, others], full[:, :, others])
    assert np.all(np.abs(lam) > 8)  # so a rule on P itself would be ~10x looser in x


def test_the_rule_gradient_matches_finite_differences():
    prob = _problem()
    th = prob.pack()
    g, dg = prob.rule_constraint(th, "lf")
    assert g.size == 2 * 9
    for i in range(0, th.size, 3):
        h = 1e-6 * max(1.0, abs(th[i]))
        e = np.zeros_like(th)
        e[i] = h
        fd = (prob.rule_constraint(th + e, "lf")[0] - prob.rule_constraint(th - e, "lf")[0]) / (2 * h)
        assert np.allclose(dg[:, i], fd, rtol=1e-4, atol=1e-6), i


def test_the_ratios_are_the_constraint_and_agree_with_the_closed_loop_power():
    prob = _problem(ratio=2.0)
    th = prob.pack()
    r = prob.rule_ratios(th, "lf")
    g, _ = prob.rule_constraint(th, "lf")
    # g = ln(ratio^2 P_open) - ln(P_closed) = 2 ln(2 / r): theta's bands, then x's
    assert np.allclose(g, 2 * np.log(2.0 / np.concatenate([r[:, 0], r[:, 1]])), rtol=1e-12)
    # The shipped BRS-T360 start drives x far above the ground below 10 mHz (its tilt sensor's noise through
    # g / omega^2): the rule sees it.
    assert r[:, 1].max() > 50


def test_a_start_that_breaks_the_rule_is_not_near_feasible():
    from offline_opt.synthesis.multistart import StartResult, _near_feasible

    cons = Constraints(lf_ratio=2.0, hf_ratio=2.0, max_sensitivity=3.0)
    ok = StartResult(0, np.zeros(1), 1.0, 1.0, 10.0, -1.0, False, 1, 1, "", 0.0, sensitivity_peaks=(2.0, 2.0),
                     hf_ratio=2.0, lf_ratio=2.1)
    assert _near_feasible(ok, cons, 30.0)
    assert not _near_feasible(dataclasses.replace(ok, lf_ratio=2.5), cons, 30.0)
    assert _near_feasible(dataclasses.replace(ok, lf_ratio=9.0), dataclasses.replace(cons, lf_ratio=0.0), 30.0)


def _write(tmp_path, fit: str, synthesis: str):
    path = tmp_path / "c.yaml"
    path.write_text("extends: brs_t360\nname: c\n" + fit + synthesis)
    return path


def test_the_configuration_asks_for_fits_down_to_the_rule(tmp_path):
    from offline_opt.models.configuration import load_configuration

    rule = ("synthesis:\n  low_frequency_ratio: 2.0\n  sources:\n    low_frequency_ratio: \"assumed: a test\"\n")
    with pytest.raises(ConfigError, match=r"c\.yaml: fit\.noise_bottom_hz: the low-frequency rule"):
        load_configuration(str(_write(tmp_path, "", rule)))
    fit = "fit:\n  noise_bottom_hz: 1.0e-3\n  sources:\n    noise_bottom_hz: \"assumed: a test\"\n"
    cfg = load_configuration(str(_write(tmp_path, fit, rule)))
    assert cfg.fit.noise_band_hz == (1.0e-3, 512.0)
    assert Constraints.of(cfg.synthesis).lf_ratio == 2.0
    low = fit.replace("1.0e-3", "1.0e-4")
    with pytest.raises(ConfigError, match=r"fit\.noise_bottom_hz: must be 0 .* got 0\.0001"):
        load_configuration(str(_write(tmp_path, low, rule)))


def test_without_the_keys_the_fits_and_constraints_are_as_before():
    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import fit_specs

    cfg = load_configuration("brs_t360")
    assert cfg.fit.noise_band_hz == (cfg.fit.band_hz[0], cfg.fit.noise_top_hz)
    assert Constraints.of(cfg.synthesis).lf_ratio == 0.0
    assert {s.params["band_hz"] for s in fit_specs(cfg) if not s.name.startswith("W_")} == {(1.0e-2, 512.0)}


def test_the_weights_are_fitted_from_weight_bottom_hz_and_only_when_it_is_set(tmp_path):
    """fit.weight_bottom_hz moves the W fits' band down (the cost integrates W below the design band, where a fit
    from band_hz[0] extrapolates differently under each BLAS kernel); unset, the W specs are the design band's,
    so the fit cache's keys, and the designs, do not move; out of range, the key is named."""
    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import fit_specs

    default = load_configuration("brs_t360")
    assert default.fit.weight_band_hz == default.fit.band_hz
    assert {s.params["band_hz"] for s in fit_specs(default) if s.name.startswith("W_")} == {(1.0e-2, 1.0e2)}
    fit = "fit:\n  weight_bottom_hz: 1.0e-3\n  sources:\n    weight_bottom_hz: \"assumed: a test\"\n"
    cfg = load_configuration(str(_write(tmp_path, fit, "")))
    assert {s.params["band_hz"] for s in fit_specs(cfg) if s.name.startswith("W_")} == {(1.0e-3, 1.0e2)}
    # the noises keep theirs, and a spec's key changes with its band (a new fit, not the cached one)
    assert [s.params for s in fit_specs(cfg) if not s.name.startswith("W_")] == \
        [s.params for s in fit_specs(default) if not s.name.startswith("W_")]
    assert {s.key() for s in fit_specs(cfg) if s.name == "W_x"} != {s.key() for s in fit_specs(default) if s.name == "W_x"}
    with pytest.raises(ConfigError, match=r"fit\.weight_bottom_hz: must be 0 .* got 0\.0001"):
        load_configuration(str(_write(tmp_path, fit.replace("1.0e-3", "1.0e-4"), "")))
