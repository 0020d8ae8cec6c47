"""ISI platform against the figures computed from the paper's Appendix B table."""
import numpy as np
import pytest

from offline_opt.models.configuration import load_configuration
from offline_opt.models.isi import IsiModel


@pytest.fixture(scope="module")
def isi():
    return IsiModel(load_configuration("omnisens").isi)


def test_geometry_and_tilt_stiffness(isi):
    # computed from the paper's Appendix B table: h = z_CoG - z_LZMP, h_s, k_theta (g = 9.81).
    assert isi.h == pytest.approx(0.0821, abs=1e-9)
    assert isi.h_s == pytest.approx(0.2051, abs=1e-9)
    assert isi.k_theta == pytest.approx(4029.7, abs=0.05)


def test_coupled_modes(isi):
    # Same source: 1.105 Hz and 1.642 Hz for M = diag(m_u, J_yy).
    lo, hi = isi.modes_hz()
    assert lo == pytest.approx(1.105, abs=5e-4)
    assert hi == pytest.approx(1.642, abs=5e-4)


def test_poles_carry_the_configured_damping(isi):
    poles = isi.actuator_to_platform().poles()
    zeta = -poles.real / np.abs(poles)
    assert np.allclose(zeta, isi.params.damping_ratio, rtol=1e-6)
    assert np.allclose(sorted(np.abs(poles) / (2 * np.pi) / np.sqrt(1 - zeta**2))[::2], isi.modes_hz(), rtol=1e-3)


def test_static_and_high_frequency_limits(isi):
    g2p = isi.ground_to_platform().freqresp([1e-5])[:, :, 0]
    assert np.allclose(g2p, np.eye(2), atol=1e-6)  # the platform follows the ground at DC
    act = isi.actuator_to_platform().freqresp([1e-5])[:, :, 0]
    assert np.allclose(act.real, np.linalg.inv(isi.K), rtol=1e-6)  # static compliance K^-1
    f = 1e3
    hf = isi.actuator_to_platform().freqresp([f])[:, :, 0]
    mass_line = -1 / ((2 * np.pi * f) ** 2 * np.diag(isi.M))
    assert np.allclose(np.diag(hf).real, mass_line, rtol=1e-3)


def test_response_matches_the_equation_of_motion(isi):
    rng = np.random.default_rng(1)
    for f in rng.uniform(0.05, 20, 5):
        s = 2j * np.pi * f
        dyn = isi.M * s**2 + isi.C * s + isi.K
        expected_act = np.linalg.inv(dyn)
        expected_g = np.linalg.solve(dyn, isi.C * s + isi.K)
        assert np.allclose(isi.actuator_to_platform().freqresp([f])[:, :, 0], expected_act, rtol=1e-9)
        assert np.allclose(isi.ground_to_platform().freqresp([f])[:, :, 0], expected_g, rtol=1e-9)
