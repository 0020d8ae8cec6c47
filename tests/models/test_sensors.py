"""Reference mass, BRS, T360 and HoQI models against the paper's formulas and the anchors."""
import numpy as np
import pytest

from offline_opt.models.brs import brs_thermal_torque_asd, brs_tilt_noise_asd
from offline_opt.models.configuration import load_configuration
from offline_opt.models.hoqi import hoqi_asd
from offline_opt.models.noise_models import NoiseModels
from offline_opt.models.reference_mass import K_BOLTZMANN, ReferenceMass
from offline_opt.models.t360 import t360_accel_asd, t360_displacement_asd


@pytest.fixture(scope="module")
def rm():
    return ReferenceMass(load_configuration("omnisens").sensors.reference_mass)


def test_reference_mass_modes_and_thermal_anchor(rm):
    # computed from the paper's Appendix A table: kappa_el + p_d m g = 0.0123 N m/rad, tilt mode 18.1 mHz,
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


# pygwinc 0.6.2, gwinc/noise/seismic.py, seismic_BSC_ISI_6D: the 6D interferometric isolator's self-noise
# (after Mow-Lowry and Martynov, arXiv 1801.01468), typed in from the package's tables.
PYGWINC_ROTATION = {0.01: 2e-11, 0.1: 1e-12, 0.2: 6e-13, 0.5: 3e-13}  # rad/rtHz
PYGWINC_TRANSLATION = {0.01: 1e-7, 0.1: 3e-11, 0.2: 6e-12, 0.5: 3e-13}  # m/rtHz (tilt-limited below 0.5 Hz)


def test_omnisens_tilt_noise_is_pygwincs_6d_rotation_noise():
    """The shipped HoQI table is pygwinc's rotation self-noise referred through our p_r; the whole tilt noise
    (readout and the fibre's thermal torque) follows the public figure within 10 % at 0.01-0.5 Hz."""
    models = NoiseModels(load_configuration("omnisens"))
    f = np.array(list(PYGWINC_ROTATION))
    assert np.allclose(models.inertial_noise("theta", f), list(PYGWINC_ROTATION.values()), rtol=0.10, atol=0)


def test_omnisens_translation_with_its_tilt_term_is_within_3_db_of_pygwincs_6d_translation_noise():
    """pygwinc's translation self-noise is tilt-limited below 0.5 Hz (g/w^2 times its rotation floor); ours is the
    reference mass's readout through the pendulum, with the same g/w^2 tilt term added in power.  Two models
    of the same instrument family: within 3 dB at 0.01, 0.1, 0.2 and 0.5 Hz."""
    models = NoiseModels(load_configuration("omnisens"))
    f = np.array(list(PYGWINC_TRANSLATION))
    ours = np.hypot(models.inertial_noise("x", f), 9.81 / (2 * np.pi * f) ** 2 * models.inertial_noise("theta", f))
    db = 20 * np.log10(ours / np.array(list(PYGWINC_TRANSLATION.values())))
    assert np.all(np.abs(db) < 3.0), db


def test_the_brs_is_the_crs_mechanics_with_the_hoqi_readout():
    """The BRS carries the CRS's public parameters (mpross/CRS-Analysis, CRSSpec_RSI.m): I = 0.0941 kg m^2,
    f0 = 17.8 mHz, Q = 294, R = 0.1524 m, T = 293 K; its thermal tilt noise is the structural-damping form
    tau/(I w^2), tau^2 = 4 k_B T I w0^2/(Q w), evaluated here independently at 0.1 and 1 Hz.  A readout plus
    thermal model lies below what an interferometric rotation sensor has demonstrated, about 2e-10 rad/rtHz
    over 0.2-30 Hz (Ross et al. 2021, arXiv 2101.01243)."""
    p = load_configuration("brs_t360").sensors.brs
    assert (p.I_beam, round(1 / p.period_s, 4), p.q_flexure, p.arm_m, p.temperature) == (0.0941, 0.0178, 294.0, 0.1524, 293.0)
    for f in (0.1, 1.0):
        w, w0 = 2 * np.pi * f, 2 * np.pi * 0.0178
        thermal = np.sqrt(4 * 1.380649e-23 * 293.0 * 0.0941 * w0**2 / (294.0 * w)) / (0.0941 * w**2)
        assert brs_tilt_noise_asd(p, [f], [0.0])[0] == pytest.approx(thermal, rel=0.01)
    models = NoiseModels(load_configuration("brs_t360"))
    assert np.all(models.inertial_noise("theta", [0.2, 1.0, 10.0, 30.0]) < 2e-10)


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


def test_the_t360_stand_in_is_the_t240_specification():
    """The T240 specification (B. Lantz, SEI_sensor_noise.m T240spec; pygwinc): 1.4e-7, 1.1e-11 and 1.0e-12 m/rtHz
    at 0.01, 1 and 10 Hz, and 3.12e-10 m/s^2/rtHz flat from 0.08 to 0.23 Hz."""
    p = load_configuration("brs_t360").sensors.t360
    for f, x in ((0.01, 1.4e-7), (1.0, 1.1e-11), (10.0, 1.0e-12)):
        assert t360_displacement_asd(p, [f])[0] == pytest.approx(x, rel=1e-3)
    for f in (0.08, 0.1, 0.15, 0.23):
        assert t360_accel_asd(p, [f])[0] == pytest.approx(3.12e-10, rel=1e-3)


def test_hoqi_interpolates_its_table_log_log_and_continues_its_end_slopes():
    p = load_configuration("omnisens").hoqi
    f, a = np.array(p.freq_hz), np.array(p.asd_m)
    mid = np.sqrt(f[1] * f[2])
    assert hoqi_asd(p, [mid])[0] == pytest.approx(np.sqrt(a[1] * a[2]), rel=1e-12)
    slope = np.log(a[1] / a[0]) / np.log(f[1] / f[0])
    assert hoqi_asd(p, [f[0] / 10])[0] == pytest.approx(a[0] * 10 ** (-slope), rel=1e-12)
