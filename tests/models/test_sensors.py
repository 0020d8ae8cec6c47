"""Reference mass, BRS, T360 and HoQI models against the paper's formulas and the anchors."""
import numpy as np
import pytest

from offline_opt.models.brs import brs_thermal_torque_asd, brs_tilt_noise_asd
from offline_opt.models.configuration import load_configuration
from offline_opt.models.hoqi import hoqi_asd
from offline_opt.models.reference_mass import K_BOLTZMANN, ReferenceMass
from offline_opt.models.t360 import t360_accel_asd, t360_displacement_asd


@pytest.fixture(scope="module")
def rm():
    return ReferenceMass(load_configuration("omnisens").sensors.reference_mass)


def test_reference_mass_modes_and_thermal_anchor(rm):
    # noise_anchors.md: kappa_el + p_d m g = 0.0123 N m/rad, tilt mode 18.1 mHz,
    # thermal torque about 2.2e-14 N m/rtHz at 0.1 Hz (293 K).
    assert rm.kappa == pytest.approx(0.0123, abs=5e-5)
    assert rm.tilt_hz == pytest.approx(0.0181, abs=5e-5)
    assert rm.pendulum_hz == pytest.approx(np.sqrt(9.834 / 0.7) / (2 * np.pi))
    assert rm.thermal_torque_asd([0.1])[0] == pytest.approx(2.2e-14, rel=0.02)


def test_reference_mass_transfer_functions_solve_the_linearised_eom(rm):
    """Solve the paper's three linear EoMs in the Laplace domain and compare with the closed forms."""
    p = rm.params
    for f in (0.01, 0.3, 2.0, 15.0):
        s = 2j * np.pi * f
        # [x_m, phi_m] unknowns, x_t = 1:  (s^2 + g/l) x_m = g/l ;
        # (s^2 + kappa/I) phi_m - kappa/(I l) x_m = -kappa/(I l)
        A = np.array([[s**2 + p.g / p.p_l, 0], [-rm.kappa / (p.I_m * p.p_l), s**2 + rm.kappa / p.I_m]])
        b = np.array([p.g / p.p_l, -rm.kappa / (p.I_m * p.p_l)])
        xm, phim = np.linalg.solve(A, b)
        assert rm.xm_over_xt([f])[0] == pytest.approx(xm, rel=1e-12)
        assert rm.phim_over_xt([f])[0] == pytest.approx(phim, rel=1e-12)
        assert rm.dx_over_xt([f])[0] == pytest.approx(1 - xm, rel=1e-12)
        assert rm.dy_over_xt([f])[0] == pytest.approx(2 * rm.p_r * phim, rel=1e-12)


def test_reference_mass_noise_asymptotes(rm):
    n = 2e-14
    hf = rm.x_noise_asd([100.0], [n])[0]
    assert hf == pytest.approx(n, rel=1e-3)  # above the pendulum mode the readout is inertial
    f_lo = 0.01
    lo = rm.x_noise_asd([f_lo], [n])[0]
    expected = n * rm.params.g / (rm.params.p_l * (2 * np.pi * f_lo) ** 2)  # readout / (p_l w^2 / g)
    assert lo == pytest.approx(expected, rel=1e-3)
    # theta: readout sqrt(2) n / (2 p_r) at high frequency; thermal tau/kappa well below the tilt mode.
    assert rm.theta_noise_asd([100.0], [n])[0] == pytest.approx(np.sqrt(2) * n / (2 * rm.p_r), rel=1e-3)
    f = 1e-3
    thermal = np.sqrt(4 * K_BOLTZMANN * rm.params.temperature * rm.params.phi_eff * rm.params.kappa_el / (2 * np.pi * f))
    assert rm.theta_noise_asd([f], [0.0])[0] == pytest.approx(thermal / rm.kappa, rel=0.01)


def test_brs_noise_form():
    p = load_configuration("brs_t360").sensors.brs
    kappa = p.I_beam * (2 * np.pi / p.period_s) ** 2
    f = 0.1
    # Anchors: thermal torque sqrt(4 k_B T kappa / (Q omega)).
    expected = np.sqrt(4 * K_BOLTZMANN * p.temperature * kappa / (p.q_flexure * 2 * np.pi * f))
    assert brs_thermal_torque_asd(p, [f])[0] == pytest.approx(expected, rel=1e-12)
    # Far above the resonance the tilt noise is the readout; far below it rises as (f0/f)^2.
    n = 2e-14
    readout = np.sqrt(2) * n / (2 * p.arm_m)
    assert brs_tilt_noise_asd(p, [50.0], [n])[0] == pytest.approx(readout, rel=1e-3)
    f0 = 1 / p.period_s
    low = brs_tilt_noise_asd(p, [f0 / 100], [n])[0]
    thermal_low = brs_thermal_torque_asd(p, [f0 / 100])[0] / (p.I_beam * (2 * np.pi * f0 / 100) ** 2)
    assert low == pytest.approx(np.hypot(readout * 1e4, thermal_low), rel=2e-3)


def test_t360_table_and_units():
    p = load_configuration("brs_t360").sensors.t360
    for f, a in zip(p.freq_hz, p.accel_asd_nm_s2):
        assert t360_accel_asd(p, [f])[0] == pytest.approx(a * 1e-9, rel=1e-12)
    # Lantz's T240 spec (noise_anchors.md): 7.9e-10 m/rtHz at 0.1 Hz, 1.1e-11 at 1 Hz.
    assert t360_displacement_asd(p, [0.1])[0] == pytest.approx(7.9e-10, rel=1e-3)
    assert t360_displacement_asd(p, [1.0])[0] == pytest.approx(1.1e-11, rel=1e-3)


def test_hoqi_anchors():
    p = load_configuration("omnisens").hoqi
    assert hoqi_asd(p, [100.0])[0] == pytest.approx(2e-14, rel=0.01)
    assert hoqi_asd(p, [0.01])[0] == pytest.approx(7e-11, rel=0.01)
