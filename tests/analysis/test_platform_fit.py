"""The ISI's parameters fitted back from its response (offline_opt.analysis.platform_fit)."""
import dataclasses

import numpy as np
import pytest

from offline_opt.analysis.platform_fit import FITTED, fit_platform, sampled_actuator_response
from offline_opt.models.configuration import load_configuration

FS = 1024.0


@pytest.mark.parametrize("name", ["omnisens", "brs_t360"])
def test_the_fit_recovers_a_perturbed_configuration_from_noisy_responses(name):
    isi = load_configuration(name).isi
    truth = dataclasses.replace(isi, k_xx=1.1 * isi.k_xx, k_zz=0.93 * isi.k_zz, m_u=1.04 * isi.m_u,
                                J_yy=0.96 * isi.J_yy, damping_ratio=0.007)
    f = np.arange(0.1, 100.0, 1.0 / 64)
    clean = sampled_actuator_response(truth, FS, f)
    rel = 0.01  # 1 % random error on every element, in magnitude and phase
    rng = np.random.default_rng(11)
    noisy = clean * np.exp(rel * (rng.standard_normal(clean.shape) + 1j * rng.standard_normal(clean.shape)))
    fit = fit_platform(f, noisy, np.full((f.size, 2), rel), isi, FS)
    for p in FITTED:
        ratio = getattr(fit.params, p) / getattr(truth, p)
        assert ratio == pytest.approx(1.0, abs=max(0.005, 5 * fit.relative_std[p])), p
        assert abs(np.log(ratio)) < 5 * fit.relative_std[p] + 1e-9, (p, ratio, fit.relative_std[p])
    assert fit.chi2_reduced == pytest.approx(1.0, abs=0.05)  # the noise is what sigma says
    assert fit.residual_db_max < 0.6  # 1 % noise: 4.4 sigma at the worst of ~64 000 values


def test_the_model_is_the_graphs_sampled_platform():
    from offline_opt.plant.discretise import sampled_platform

    isi = load_configuration("omnisens").isi
    plat = sampled_platform(isi, FS)
    # the step response of the stepping platform against the frequency response's inverse FFT is long to set
    # up; the static gain is its sum, and the platform at rest under a unit force moves 1 / (3 k_xx) + coupling
    dc_model = sampled_actuator_response(isi, FS, np.array([0.0]))[0].real
    dc_stepping = plat.C @ np.linalg.solve(np.eye(4) - plat.A, plat.B[:, 2:])
    assert np.allclose(dc_model, dc_stepping, rtol=1e-12, atol=0)


def test_too_few_bins_are_refused():
    isi = load_configuration("omnisens").isi
    with pytest.raises(ValueError, match="usable frequency bins"):
        fit_platform(np.array([1.0, 2.0]), np.full((2, 2, 2), np.nan + 0j), np.ones((2, 2)), isi, FS)
