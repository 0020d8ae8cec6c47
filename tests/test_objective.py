"""The design problem's scores: grid gradients against finite differences, exact norms against the grid."""
import functools

import numpy as np
import pytest

from conftest import plant_for
from offline_opt.objective import DesignProblem
from offline_opt.synthesis import Orders, initial_filters


@functools.lru_cache(maxsize=None)
def _problem(name, wide=False):
    """A seeded initial design whose closed loop is stable (drawn as the synthesis draws its starts)."""
    gp = plant_for(name)
    orders = Orders(K_x=4, K_theta=3, H_x=3, H_theta=1)
    rng = np.random.default_rng(0)
    f = np.logspace(-6, 5, 3001) if wide else None
    for i in range(50):
        prob = DesignProblem(gp, initial_filters(gp, orders, rng, i), gamma=30.0, f_grid=f, stability_margin=3e-4)
        if prob.abscissa(prob.pack()) < 0:
            return prob
    raise AssertionError("no stable initial design in 50 seeded draws")


@pytest.mark.parametrize("name", ["omnisens", "brs_t360"])
def test_grid_gradients_match_finite_differences(name):
    prob = _problem(name)
    th = prob.pack()
    J, dJ, c, dc = prob.grid(th)
    k = int(np.argmax(c))
    for i in range(th.size):
        h = 1e-6 * max(1.0, abs(th[i]))
        e = np.zeros_like(th)
        e[i] = h
        Jp, _, cp, _ = prob.grid(th + e, grad=False)
        Jm, _, cm, _ = prob.grid(th - e, grad=False)
        assert (Jp - Jm) / (2 * h) == pytest.approx(dJ[i], rel=1e-4, abs=1e-7 * np.abs(dJ).max())
        assert (cp[k] - cm[k]) / (2 * h) == pytest.approx(dc[k, i], rel=1e-4, abs=1e-7 * np.abs(dc[k]).max())


def test_exact_norms_agree_with_a_dense_grid():
    prob = _problem("omnisens", wide=True)
    th = prob.pack()
    J, _, c, _ = prob.grid(th, grad=False)
    ex = prob.exact(th)
    assert ex.abscissa < 0
    assert ex.h2_sq == pytest.approx(J, rel=2e-3)
    grid_peak = np.sqrt(c.max()) * prob.gamma
    assert grid_peak <= ex.z1_peak * (1 + 1e-6)  # AB13DD finds the true peak
    assert grid_peak >= 0.9 * ex.z1_peak


class _SmallPlant:
    """A random, stable, well-conditioned generalized plant with the contract's shape (6 x 10)."""

    def __init__(self, seed=3, n=8):
        from offline_opt.statespace import StateSpace

        rng = np.random.default_rng(seed)
        A = -np.diag(rng.uniform(0.5, 5.0, n)) + 0.3 * rng.standard_normal((n, n))
        A -= np.eye(n) * (np.max(np.linalg.eigvals(A).real) + 0.5)
        B = rng.standard_normal((n, 10))
        B[:, [6, 8]] = 0.0  # u1 and u3 only add to y2 and y4, as in the real plant
        C = rng.standard_normal((6, n))
        D = np.zeros((6, 10))
        D[2:, :6] = 0.3 * rng.standard_normal((4, 6))  # sensor noise feeds y directly
        D[3, 6] = D[5, 8] = 1.0  # y2 <- u1 and y4 <- u3, as in the real plant
        self.ss = StateSpace(A, B, C, D)

    def freqresp(self, f):
        return self.ss.freqresp(f)


def test_exact_h2_gradient_by_adjoint_matches_the_grid_gradient():
    """The adjoint (Lyapunov) gradient against the grid's analytic gradient, on a well-conditioned plant."""
    from offline_opt.objective import h2_squared
    from offline_opt.tunable import TunableFilter

    gp = _SmallPlant()
    filters = [TunableFilter.blend_from_poles([-1.0], 1), TunableFilter.from_zpk("K", [-2.0], [-0.5, -8.0], 0.3),
               TunableFilter.blend_from_poles([-0.7, -1.5], 2), TunableFilter.from_zpk("K", [-1.0], [-0.3, -6.0], 0.2)]
    prob = DesignProblem(gp, filters, gamma=1e6, f_grid=np.logspace(-5, 5, 4001))
    th = prob.pack()
    assert prob.abscissa(th) < 0
    assert h2_squared(prob._scaled_closed_loop(th), output=1)[1] == "lyapunov"
    J_grid, dJ, _, _ = prob.grid(th)
    J, g = prob.exact_h2_gradient(th)
    assert J == pytest.approx(J_grid, rel=1e-4)
    assert np.allclose(g, dJ, rtol=1e-3, atol=1e-4 * np.abs(dJ).max())


def test_loop_abscissa_gradients_match_finite_differences():
    prob = _problem("brs_t360")
    rng = np.random.default_rng(5)
    th = prob.pack() + 0.05 * rng.standard_normal(prob.n_params)
    values, jac = prob.loop_abscissae_and_jacobian(th)
    assert np.allclose(values, prob.loop_abscissae(th))
    for j in range(th.size):
        e = np.zeros_like(th)
        e[j] = 1e-6
        fd = (prob.loop_abscissae(th + e) - prob.loop_abscissae(th - e)) / 2e-6
        assert np.allclose(jac[:, j], fd, rtol=1e-4, atol=1e-7 * max(1.0, np.abs(jac).max()))


@pytest.mark.parametrize("name", ["omnisens", "brs_t360"])
def test_loop_poles_are_poles_of_the_whole_closed_loop(name):
    """The cascade: every pole of K_theta p_theta and K_x p_x is a pole of the 100-state closed loop."""
    prob = _problem(name)
    th = prob.pack()
    full = np.linalg.eigvals(np.real(prob.closed_loop(th)[0]))
    for loop in range(2):
        for ev in np.linalg.eigvals(np.real(prob.loop_matrix(th, loop))):
            assert np.min(np.abs(full - ev)) <= 1e-6 * abs(ev)
