"""The sampled loop's full-order H2 bound (offline_opt/synthesis/sampled_bound.py)."""
import numpy as np
import pytest
import scipy.linalg

from offline_opt.synthesis.sampled_bound import dare_multiprecision, discrete_h2_bound


def test_the_doubling_dare_solves_what_scipy_solves_on_a_well_conditioned_problem():
    rng = np.random.default_rng(3)
    A = 0.6 * rng.standard_normal((6, 6))
    B = rng.standard_normal((6, 2))
    Q, R = np.eye(6), np.diag([1.0, 0.3])
    X, residual = dare_multiprecision(A, B, Q, R)
    ref = scipy.linalg.solve_discrete_are(A, B, Q, R)
    assert np.max(np.abs(X - ref)) <= 1e-10 * np.max(np.abs(ref)) and residual < 1e-40


def _plant(seed=5, n=5):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    B1 = np.hstack([rng.standard_normal((n, 2)), np.zeros((n, 2))])  # process noise; measurement noise below
    B2 = rng.standard_normal((n, 1))
    C1 = rng.standard_normal((1, n))
    C2 = rng.standard_normal((2, n))
    D21 = np.hstack([0.3 * rng.standard_normal((2, 2)), 0.5 * np.eye(2)])  # correlated with the process noise
    return A, B1, B2, C1, C2, D21


def test_the_bound_is_the_cost_of_the_controller_it_realises():
    """J(rho)^2 = tr(C1 Y C1') + tr(X L Psi L') (separation) against the closed loop of that controller built
    by hand, its stationary variance of z and of rho u from a discrete Lyapunov equation (scipy); and the floor,
    the one-step prediction error, lies below it."""
    A, B1, B2, C1, C2, D21 = _plant()
    r = discrete_h2_bound(A, B1, B2, C1, C2, D21, rho_sq=(1e-2,), with_controller=True)
    L, F, R = r["controller"]
    n = A.shape[0]
    # states [x, x_hat]: x+ = A x - B2 F x_hat + B1 w; x_hat+ = L C2 x + (A - B2 F - L C2) x_hat + L D21 w
    Acl = np.block([[A, -B2 @ F], [L @ C2, A - B2 @ F - L @ C2]])
    Bcl = np.vstack([B1, L @ D21])
    P = scipy.linalg.solve_discrete_lyapunov(Acl, Bcl @ Bcl.T)
    Cz = np.hstack([C1, np.zeros((1, n))])
    Cu = np.hstack([np.zeros((1, n)), -F])
    cost_sq = (Cz @ P @ Cz.T + Cu @ P @ Cu.T * R[0, 0]).item()
    assert r["h2_cost"] ** 2 == pytest.approx(cost_sq, rel=1e-9)
    assert r["floor"] < r["h2_cost"]
    z_only = (Cz @ P @ Cz.T).item()
    assert r["floor"] ** 2 <= z_only * (1 + 1e-12)


def test_a_vanishing_penalty_pins_the_infimum_between_floor_and_cost():
    A, B1, B2, C1, C2, D21 = _plant(seed=8)
    costs = [discrete_h2_bound(A, B1, B2, C1, C2, D21, rho_sq=(r,))["h2_cost"] for r in (1e-1, 1e-3, 1e-6)]
    assert costs[0] > costs[1] > costs[2]  # a cheaper control penalty, a lower optimum
    floor = discrete_h2_bound(A, B1, B2, C1, C2, D21, rho_sq=(1e-6,))["floor"]
    assert floor <= costs[2]
