"""The Riccati baseline's solver (offline_opt.riccati) against SciPy and python-control on small plants.

Reference: the H2-optimal output-feedback controller of Zhou, Doyle and Glover, *Robust and Optimal
Control* (1996), Theorem 14.7, as python-control's h2syn (SLICOT SB10HD) computes it.
"""
import numpy as np
import pytest
import scipy.linalg as sl

from offline_opt import riccati as rc


def _structured(seed):
    """A stable (A, B, C) with a controllable part, an uncontrollable lightly damped pair that drives it,
    and an unobservable state: the three kinds of mode the generalized plant holds."""
    rng = np.random.default_rng(seed)
    A = np.zeros((6, 6))
    A[:3, :3] = rng.standard_normal((3, 3)) - 3 * np.eye(3)
    A[:3, 3:5] = rng.standard_normal((3, 2))
    A[3:5, 3:5] = [[-0.01, 5.0], [-5.0, -0.01]]
    A[5, :3], A[5, 5] = 1.0, -1e-3
    B = np.zeros((6, 2))
    B[:3] = rng.standard_normal((3, 2))
    C = np.zeros((2, 6))
    C[:, :5] = rng.standard_normal((2, 5))
    return A, B, C


def test_the_structural_split_is_exactly_block_triangular():
    A, B, _C = _structured(0)
    Z, k = rc._staircase(A, B)
    At = Z.T @ A @ Z
    assert k == 3 + 1  # the three driven states, and the unobservable one they drive
    assert np.all(At[k:, :k] == 0.0) and np.all((Z.T @ B)[k:] == 0.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_care_equals_scipy_where_scipy_succeeds(seed):
    A, B, C = _structured(seed)
    R = np.diag([0.5, 2.0])
    X = rc.care(A, B, C, R)
    ref = sl.solve_continuous_are(A, B, C.T @ C, R)
    assert np.max(np.abs(X - ref)) <= 1e-9 * np.max(np.abs(ref))
    assert rc.care_residual(A, B, C, R, X) < 1e-12


def test_care_of_a_scalar_is_the_quadratic_root():
    # -2x - x^2 + 1 = 0: x = sqrt(2) - 1
    assert rc.care(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.eye(1))[0, 0] == pytest.approx(
        np.sqrt(2) - 1, rel=1e-12)


@pytest.mark.parametrize("seed", [1, 4])
def test_the_h2_controller_equals_h2syn(seed):
    control = pytest.importorskip("control")
    pytest.importorskip("slycot")
    rng = np.random.default_rng(seed)
    n, nw, nu, ny, rho = 6, 3, 2, 2, 0.1
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 1.0) * np.eye(n)
    B1, B2 = rng.standard_normal((n, nw)), rng.standard_normal((n, nu))
    C1, C2, D21 = rng.standard_normal((1, n)), rng.standard_normal((ny, n)), rng.standard_normal((ny, nw))
    Ak, Bk, F, residuals = rc.h2_controller(A, B1, B2, C1, C2, D21, rho)
    assert max(residuals) < 1e-12
    Acl = np.block([[A, B2 @ F], [Bk @ C2, Ak]])
    Bcl = np.vstack([B1, Bk @ D21])
    Ccl = np.block([[C1, np.zeros((1, n))], [np.zeros((nu, n)), rho * F]])
    ours = np.sqrt(np.trace(Ccl @ sl.solve_continuous_lyapunov(Acl, -Bcl @ Bcl.T) @ Ccl.T))
    P = control.ss(A, np.hstack([B1, B2]), np.vstack([C1, np.zeros((nu, n)), C2]),
                   np.vstack([np.zeros((1, nw + nu)), np.hstack([np.zeros((nu, nw)), rho * np.eye(nu)]),
                              np.hstack([D21, np.zeros((ny, nu))])]))
    cl = P.lft(control.h2syn(P, ny, nu))
    theirs = np.sqrt(np.trace(cl.C @ sl.solve_continuous_lyapunov(cl.A, -cl.B @ cl.B.T) @ cl.C.T))
    assert ours == pytest.approx(theirs, rel=1e-9)
