"""State-space helpers against analytic results."""
import numpy as np
import pytest

from offline_opt.statespace import StateSpace, ss_to_zpk, zpk_to_ss
from offline_opt.models.tilt import tilt_coupling, tilt_coupling_ss


def test_zpk_realisation_matches_the_rational_function():
    rng = np.random.default_rng(3)
    zeros = [-1.0, -3 + 4j, -3 - 4j, -0.2]
    poles = [-0.5, -2 + 10j, -2 - 10j, -50.0, -0.01]
    sys = zpk_to_ss(zeros, poles, 7.0)
    f = rng.uniform(1e-3, 100, 20)
    s = 2j * np.pi * f
    expected = 7.0 * np.prod(s[:, None] - zeros, axis=1) / np.prod(s[:, None] - poles, axis=1)
    assert np.allclose(sys.freqresp(f)[0, 0], expected, rtol=1e-10)
    z, p, k = ss_to_zpk(sys)
    assert np.allclose(_matched(p, poles), poles, rtol=1e-8)
    assert np.allclose(_matched(z, zeros), zeros, rtol=1e-6)
    assert k == pytest.approx(7.0, rel=1e-8)


def _matched(found, expected) -> np.ndarray:
    """``found`` reordered to pair each with the nearest of ``expected`` (a least-distance assignment): sorting
    complex roots orders a conjugate pair by its real parts, which differ in the last bit between BLAS kernels."""
    from scipy.optimize import linear_sum_assignment

    found, expected = np.asarray(found, complex), np.asarray(expected, complex)
    assert found.shape == expected.shape
    rows, cols = linear_sum_assignment(np.abs(expected[:, None] - found[None, :]))
    return found[cols[np.argsort(rows)]]


def test_a_complex_zero_pair_finds_a_section_when_a_real_zero_took_the_pole_pairs_room():
    """The greedy placement (zeros by frequency, each to the nearest pole group) puts the real zero at 8 rad/s in
    the complex pole pair's section (9.5 rad/s), and the complex zero pair (20 rad/s) then has no section of two
    free places: the ValueError of an unsmoothed site spectrum (issue 24, 8).  The fallback places it."""
    zeros = [-8.0, -20 + 5j, -20 - 5j]
    poles = [-1.0, -3 + 9j, -3 - 9j]
    sys = zpk_to_ss(zeros, poles, 2.0)
    f = np.logspace(-2, 2, 30)
    s = 2j * np.pi * f
    expected = 2.0 * np.prod(s[:, None] - zeros, axis=1) / np.prod(s[:, None] - poles, axis=1)
    assert np.allclose(sys.freqresp(f)[0, 0], expected, rtol=1e-10)


def test_h2_norm_of_first_order_low_pass():
    # ||1/(s + a)||_2 = 1/sqrt(2 a)  (Zhou & Doyle, Essentials of Robust Control, Sec. 4.3).
    a = 3.0
    assert StateSpace([[-a]], [[1.0]], [[1.0]], [[0.0]]).h2_norm() == pytest.approx(1 / np.sqrt(2 * a))


def test_prescaling_keeps_the_transfer_function():
    sys = zpk_to_ss([-1.0], [-1e-3, -1e3, -2 + 5j, -2 - 5j], 1e6)
    f = np.logspace(-4, 3, 30)
    assert np.allclose(sys.prescaled().freqresp(f), sys.freqresp(f), rtol=1e-10)


def test_tilt_coupling_sign_and_regularisation():
    # x_meas = x + T theta, T = -g/s^2 = +g/omega^2 on the j omega axis (right-handed R_y(theta): the measured acceleration is x'' - g theta).
    f = np.logspace(-2, 2, 50)
    exact = tilt_coupling(f, 9.81)
    assert np.allclose(exact.imag, 0) and np.all(exact.real > 0)
    reg = tilt_coupling_ss(9.81, 1e-4).freqresp(f)[0, 0]
    assert np.max(np.abs(20 * np.log10(np.abs(reg / exact)))) < 3e-3
    assert np.max(np.abs(np.angle(reg / exact, deg=True))) < 1.8
    assert tilt_coupling_ss(9.81, 1e-4).is_stable()


def test_poles_of_a_block_triangular_system_are_its_blocks_poles():
    # x' of a block-triangular A: the eigenvalues are those of the diagonal blocks, whatever couples them
    slow = np.array([[-1e-3, 0.02], [-0.02, -1e-3]])
    fast = np.array([[-3e4, 1.0], [0.0, -2e4]])
    A = np.block([[slow, np.zeros((2, 2))], [np.full((2, 2), 3e4), fast]])
    poles = StateSpace(A, np.ones((4, 1)), np.ones((1, 4)), np.zeros((1, 1))).poles()
    assert np.allclose(np.sort_complex(poles), np.sort_complex([-1e-3 + 0.02j, -1e-3 - 0.02j, -3e4, -2e4]),
                       rtol=1e-12, atol=0)


def test_the_generalized_plants_poles_whole_are_its_blocks_poles(plant):
    # taken whole with numpy, the coupled BRS-T360 plant's T360 noise pole at -9e-4 rad/s read +2e-3
    whole, blocks = plant.ss.poles(), plant.poles()
    assert whole.size == blocks.size
    assert np.max(whole.real) == pytest.approx(np.max(blocks.real), rel=1e-6)
    assert np.max(whole.real) < 0
