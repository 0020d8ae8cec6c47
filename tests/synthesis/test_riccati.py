"""The full-order H2 baseline (offline_opt.synthesis.riccati): its Riccati solver, its bound, and the real plants.

References: the scalar Kalman-Bucy filter (Anderson and Moore, *Optimal Filtering*, 1979, ch. 3: the
error variance is the positive root of the scalar filter Riccati equation); the H2 output-feedback
controller of Zhou, Doyle and Glover, *Robust and Optimal Control* (1996), Theorem 14.7, as
python-control's h2syn (SLICOT SB10HD) computes it.
"""
import numpy as np
import pytest
import scipy.linalg as sl

from conftest import plant_for
from offline_opt.synthesis import riccati as rc


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_multiprecision_riccati_solution_equals_scipy_on_a_well_conditioned_problem(seed):
    rng = np.random.default_rng(seed)
    n, m = 5, 2
    A = rng.standard_normal((n, n))
    B, C = rng.standard_normal((n, m)), rng.standard_normal((2, n))
    R = np.diag([0.5, 2.0])
    X, residual = rc.care_multiprecision(A, B @ np.linalg.solve(R, B.T), C.T @ C)
    ref = sl.solve_continuous_are(A, B, C.T @ C, R)
    assert np.max(np.abs(X - ref)) <= 1e-10 * np.max(np.abs(ref))
    assert residual < 1e-40
    assert np.max(np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T) @ X).real) < 0  # the stabilising one


def test_the_riccati_solution_of_a_scalar_is_the_quadratic_root():
    # -2x - x^2 + 1 = 0: x = sqrt(2) - 1
    X, _ = rc.care_multiprecision(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]))
    assert X[0, 0] == pytest.approx(np.sqrt(2) - 1, rel=1e-14)


def test_the_estimation_infimum_of_a_scalar_is_the_kalman_bucy_error():
    # x' = -x + w1, y = x + r w2: error variance p solves -2p - p^2 / r^2 + 1 = 0
    r = 0.1
    out = rc.h2_estimation_infimum(np.array([[-1.0]]), np.array([[1.0, 0.0]]), np.array([[1.0]]),
                                   np.array([[1.0]]), np.array([[0.0, r]]))
    p = r ** 2 * (-1 + np.sqrt(1 + 1 / r ** 2))
    assert out["cost"] == pytest.approx(np.sqrt(p), rel=1e-13)
    assert out["states"] == 1


def _small_plant(tau):
    """x' = -x + w1; u through a Pade delay (tau; 0: none) and 1/(s + 2) to p; z = x - p; y = x - p + 0.1 w2.

    Inputs [w1, w2, u]; outputs [z, y]; with the delay a third state d: d' = -a d + u, a = 2 / tau, and
    the all-pass (1 - s tau/2) / (1 + s tau/2) = 2a d - u drives p.
    """
    if tau == 0:
        A = np.diag([-1.0, -2.0])
        B = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        C = np.array([[1.0, -1.0], [1.0, -1.0]])
    else:
        a = 2.0 / tau
        A = np.array([[-1.0, 0.0, 0.0], [0.0, -2.0, 2 * a], [0.0, 0.0, -a]])
        B = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
        C = np.array([[1.0, -1.0, 0.0], [1.0, -1.0, 0.0]])
    return A, B, C, np.array([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0]])


def _h2syn_cost(tau, rho):
    """h2syn's controller on :func:`_small_plant` with a penalty rho u, scored on z alone."""
    control = pytest.importorskip("control")
    pytest.importorskip("slycot")
    A, B, C, D = _small_plant(tau)
    P = control.ss(A, B, np.vstack([C[:1], np.zeros((1, A.shape[0])), C[1:]]),
                   np.vstack([D[:1], [[0.0, 0.0, rho]], D[1:]]))
    cl = P.lft(control.h2syn(P, 1, 1))
    Cz = np.asarray(cl.C)[:1]
    return float(np.sqrt(np.trace(Cz @ sl.solve_continuous_lyapunov(cl.A, -cl.B @ cl.B.T) @ Cz.T)))


@pytest.mark.parametrize("tau", [0.0, 0.5])
def test_h2syn_approaches_the_infimum_as_its_control_penalty_vanishes(tau):
    # u -> z = -1/(s + 2), with or without a Pade delay's all-pass: the cheap-control limit of the
    # full-order H2 cost is the estimation error of z from y, plus, with the delay, the anticausal
    # part 2a |P11(a)|^2 (the module's claim, checked against SLICOT's two-Riccati controller).
    A, B, C, D = _small_plant(tau)
    inf = rc._z2_infimum(A, B[:, :2], C[:1], C[1:], D[1:, :2], tau, rc.PREC_BITS)["cost"]
    costs = [_h2syn_cost(tau, rho) for rho in (1e-1, 1e-2, 1e-3)]
    assert all(c >= inf * (1 - 1e-9) for c in costs)  # no controller beats the infimum
    assert costs[0] > costs[1] > costs[2]
    assert costs[2] == pytest.approx(inf, rel=0.01)
    if tau:
        A0, B0, C0, D0 = _small_plant(0.0)
        no_delay = rc._z2_infimum(A0, B0[:, :2], C0[:1], C0[1:], D0[1:, :2], 0.0, rc.PREC_BITS)["cost"]
        assert inf > 1.2 * no_delay  # the delay costs something visible


@pytest.mark.slow
@pytest.mark.parametrize("name", ["omnisens", "brs_t360"])
def test_the_full_order_bound_lies_between_the_acausal_bound_and_the_open_loop(name):
    gp = plant_for(name)
    full = rc.full_order_h2(gp)
    acausal = rc.acausal_h2(gp)
    from offline_opt.synthesis.objective import h2_squared

    P = gp.ss
    open_loop = np.sqrt(h2_squared(P.select([1], list(range(rc.N_W))).prescaled(), output=0)[0])
    assert full["residual"] < 1e-30  # ten decades below what full_order_h2 itself accepts (1e-20)
    assert acausal < full["h2_cost"] < open_loop
    assert full["estimator_states"] < P.nstates  # the noise never reaches the actuator paths, W_theta unseen


def test_a_plant_whose_actuation_has_a_right_half_plane_zero_is_refused():
    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import build_generalized_plant

    # the design plant's Pade delay puts a zero at +2 / tau in u4 -> z2
    gp = build_generalized_plant(load_configuration("brs_t360"), actuation_delay_s=1.5 / 1024)
    with pytest.raises(ValueError, match="right-half-plane zero"):
        rc.full_order_h2(gp)


@pytest.mark.slow
def test_on_the_coupled_plant_the_x_loop_bound_checks_the_path_its_theta_loop_leaves():
    import dataclasses

    from offline_opt.statespace import StateSpace
    from offline_opt.synthesis.multistart import Orders, initial_filters

    gp = plant_for("brs_t360")  # the shipped design plant: coupled, tilt subtraction, actuator decoupling
    assert gp.coupled
    f = np.logspace(-2, 2, 30)
    # with K_theta = 0 the path is the ISI's own x <- u4 entry, sign of P
    zero = StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1)))
    path = rc._theta_closed_actuation(gp, zero).freqresp(f)[0, 0]
    assert np.allclose(path, -gp.blocks["p_coupled"].freqresp(f)[0, 0], rtol=1e-12)
    orders = Orders(**dataclasses.asdict(gp.config.synthesis.orders))
    filters = [flt.ss().real() for flt in initial_filters(gp, orders, np.random.default_rng(0), 0)]
    full, x_loop = rc.full_order_h2(gp), rc.x_loop_h2(gp, filters)
    assert rc.acausal_h2(gp) < full["h2_cost"] <= x_loop["h2_cost"]
