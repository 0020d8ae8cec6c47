"""Tunable filters: realisations, complementarity and analytic Jacobians."""
import numpy as np
import pytest

from offline_opt.synthesis.tunable import TunableFilter

F = np.logspace(-3, 2.5, 40)


def _fd_jac(flt, th, f, eps=1e-7):
    cols = []
    for i in range(th.size):
        e = np.zeros_like(th)
        e[i] = eps
        cols.append((flt.response(th + e, f) - flt.response(th - e, f)) / (2 * eps))
    return np.array(cols).T


def test_k_filter_from_zpk_matches_the_rational_function():
    zeros, poles, gain = [-1.0, -2.0], [-0.1, -5 + 3j, -5 - 3j], 40.0
    k = TunableFilter.from_zpk("K", zeros, poles, gain)
    s = 2j * np.pi * F
    exact = gain * (s + 1) * (s + 2) / ((s + 0.1) * (s + 5 - 3j) * (s + 5 + 3j))
    assert np.allclose(k.response(k.params, F), exact, rtol=1e-12)
    assert np.allclose(k.ss().real().freqresp(F)[0, 0], exact, rtol=1e-10)
    r, J = k.response_and_jac(k.params, F)
    assert np.allclose(J, _fd_jac(k, k.params, F), rtol=1e-5, atol=1e-6 * np.abs(J).max())


@pytest.mark.parametrize("m", [1, 2, 3])
def test_blend_is_complementary_high_pass_with_m_zeros_at_origin(m):
    poles = [-0.5, -1.0 + 1j, -1.0 - 1j, -3.0]
    h = TunableFilter.blend_from_poles(poles, zeros_at_origin=m)
    H = h.response(h.params, F)
    s = 2j * np.pi * F
    D = np.prod(s[:, None] - np.array(poles), axis=1)
    coeffs = np.real(np.poly(poles))
    L = np.polyval(np.where(np.arange(coeffs.size) >= coeffs.size - m, coeffs, 0.0), s) / D
    assert np.allclose(H, 1 - L, rtol=1e-9, atol=1e-12)
    lo = h.response(h.params, [1e-5])[0]
    assert abs(lo) < 1e-3 ** m * 10  # H ~ s^m at low frequency
    assert abs(h.response(h.params, [1e5])[0] - 1) < 1e-4
    assert np.allclose(h.ss().real().freqresp(F)[0, 0], H, rtol=1e-9, atol=1e-12)
    r, J = h.response_and_jac(h.params, F)
    assert np.allclose(J, _fd_jac(h, h.params, F), rtol=1e-5, atol=1e-6 * np.abs(J).max())


@pytest.mark.parametrize("kind", ["K", "H"])
def test_an_added_mode_of_zero_residue_leaves_the_filter_as_it_was(kind):
    """Order continuation's premise: order n + 1 contains order n.  The raised filter's response, and its
    state space's, equal the original's; its order is one higher; and a non-zero residue does change it."""
    from offline_opt.synthesis.tunable import TunableFilter

    if kind == "K":
        flt = TunableFilter.from_zpk("K", [-1.0, -3.0], [-0.1, complex(-20, 20), complex(-20, -20)], 7.0)
    else:
        flt = TunableFilter.blend_from_poles([complex(-1, 1), complex(-1, -1), -3.0], zeros_at_origin=2)
    up = flt.with_added_real_mode(5.0)
    f = np.logspace(-3, 3, 50)
    assert up.order == flt.order + 1
    assert np.allclose(up.response(up.params, f), flt.response(flt.params, f), rtol=1e-13, atol=1e-15)
    a, b = up.ss().real().freqresp(f)[0, 0], flt.ss().real().freqresp(f)[0, 0]
    assert np.allclose(a, b, rtol=1e-10, atol=1e-14)
    moved = flt.with_added_real_mode(5.0, residue=0.1)
    assert not np.allclose(moved.response(moved.params, f), flt.response(flt.params, f), rtol=1e-6)
