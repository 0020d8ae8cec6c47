"""The design problem's scores: grid gradients against finite differences, exact norms against the grid."""
import functools

import dataclasses

import numpy as np
import pytest

from conftest import PAPER_CONFIGS, plant_for
from offline_opt.synthesis.objective import Constraints, DesignProblem
from offline_opt.synthesis.multistart import Orders, initial_filters


def _constraints(gp, **given):
    """The constraints these tests were written with: the configuration's sensitivity bound and coupled damping
    cone, a margin and no damping cone unless given."""
    cfg = getattr(gp, "config", None)  # a generic plant has none: no bound, no cone
    base = Constraints.of(cfg.synthesis) if cfg is not None else Constraints()
    return dataclasses.replace(base, stability_margin=given.pop("stability_margin", 1e-4),
                               min_damping=given.pop("min_damping", 0.0), **given)


@functools.lru_cache(maxsize=None)
def _problem(name, wide=False, kind="paper"):
    """A seeded initial design whose closed loop is stable (drawn as the synthesis draws its starts), on the
    paper's P (conftest.PAPER) unless ``kind`` is "coupled" (these tests were written for the paper's cascade)."""
    gp = plant_for(name, kind)
    orders = Orders(K_x=4, K_theta=3, H_x=3, H_theta=1)
    rng = np.random.default_rng(0)
    f = np.logspace(-6, 5, 3001) if wide else None
    for i in range(50):
        # the draws these tests were written on: unity-gain frequencies up to 30 Hz (the search now draws to 12 Hz)
        prob = DesignProblem(gp, initial_filters(gp, orders, rng, i, f_u_max_hz=30.0), gamma=30.0, f_grid=f,
                             constraints=_constraints(gp, stability_margin=3e-4))
        if prob.abscissa(prob.pack()) < 0:
            return prob
    raise AssertionError("no stable initial design in 50 seeded draws")


@pytest.mark.parametrize("name", PAPER_CONFIGS)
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


def _adjoint_h2_gradient(prob, theta, h: float = 1e-30):
    """d ||T_z2||_2^2 / d theta by the adjoint Lyapunov equation, with dA, dB, dC of the closed loop by complex
    step: J = tr(C W C^T), A W + W A^T + B B^T = 0, A^T Q + Q A + C^T C = 0,
    dJ = 2 tr(Q dA W) + 2 tr(B^T Q dB) + 2 tr(C W dC^T).  The tests' independent check of the grid gradient
    (it was DesignProblem.exact_h2_gradient, which only the tests used)."""
    from offline_opt.statespace import balanced_gramians

    A, B, C, _ = (np.real(m) for m in prob.closed_loop(theta))
    # Work in balanced coordinates x = diag(S) z (the same S for every derivative).
    A, B, C, W, Q, S = balanced_gramians(A, B, C[1:2])
    J = 0.5 * float(np.trace(C @ W @ C.T) + np.trace(B.T @ Q @ B))
    g = np.zeros(theta.size)
    for j in range(theta.size):
        tc = theta.astype(complex)
        tc[j] += 1j * h
        Ac, Bc, Cc, _ = prob.closed_loop(tc)
        dA = Ac.imag / h / S[:, None] * S[None, :]
        dB = Bc.imag / h / S[:, None]
        dC = Cc[1:2].imag / h * S[None, :]
        g[j] = 2 * np.trace(Q @ dA @ W) + 2 * np.trace(B.T @ Q @ dB) + 2 * np.trace(C @ W @ dC.T)
    return J, g


def test_exact_h2_gradient_by_adjoint_matches_the_grid_gradient():
    """The adjoint (Lyapunov) gradient against the grid's analytic gradient, on a well-conditioned plant."""
    from offline_opt.synthesis.objective import h2_squared
    from offline_opt.synthesis.tunable import TunableFilter

    gp = _SmallPlant()
    filters = [TunableFilter.blend_from_poles([-1.0], 1), TunableFilter.from_zpk("K", [-2.0], [-0.5, -8.0], 0.3),
               TunableFilter.blend_from_poles([-0.7, -1.5], 2), TunableFilter.from_zpk("K", [-1.0], [-0.3, -6.0], 0.2)]
    prob = DesignProblem(gp, filters, gamma=1e6, f_grid=np.logspace(-5, 5, 4001), constraints=_constraints(gp))
    th = prob.pack()
    assert prob.abscissa(th) < 0
    assert h2_squared(prob._scaled_closed_loop(th), output=1)[1] == "lyapunov"
    J_grid, dJ, _, _ = prob.grid(th)
    J, g = _adjoint_h2_gradient(prob, th)
    assert J == pytest.approx(J_grid, rel=1e-4)
    assert np.allclose(g, dJ, rtol=1e-3, atol=1e-4 * np.abs(dJ).max())


@pytest.mark.parametrize("name", PAPER_CONFIGS)
def test_loop_abscissa_gradients_match_finite_differences(name):
    prob = _problem(name)
    rng = np.random.default_rng(5)
    th = prob.pack() + 0.05 * rng.standard_normal(prob.n_params)
    values, jac = prob.loop_abscissae_and_jacobian(th)
    assert np.allclose(values, prob.loop_abscissae(th))
    for j in range(th.size):
        e = np.zeros_like(th)
        e[j] = 1e-6
        fd = (prob.loop_abscissae(th + e) - prob.loop_abscissae(th - e)) / 2e-6
        assert np.allclose(jac[:, j], fd, rtol=1e-4, atol=1e-7 * max(1.0, np.abs(jac).max()))


@pytest.mark.parametrize("name", PAPER_CONFIGS)
def test_loop_poles_are_poles_of_the_whole_closed_loop(name):
    """The cascade: every pole of K_theta p_theta and K_x p_x is a pole of the 100-state closed loop."""
    prob = _problem(name)
    th = prob.pack()
    full = np.linalg.eigvals(np.real(prob.closed_loop(th)[0]))
    for loop in range(2):
        for ev in np.linalg.eigvals(np.real(prob.loop_matrix(th, loop))):
            assert np.min(np.abs(full - ev)) <= 1e-6 * abs(ev)


@pytest.mark.parametrize("name", ["omnisens", "brs_t360"])
def test_on_the_coupled_plant_the_coupled_loops_poles_are_poles_of_the_whole_closed_loop(name):
    """On the coupled design plant the loop the cross terms close is P's own: its poles (above the tilt
    regularisation's floor) are poles of the whole closed loop."""
    prob = _problem(name, kind="coupled")
    th = prob.pack()
    full = np.linalg.eigvals(np.real(prob._scaled_closed_loop(th).A))
    ev = np.linalg.eigvals(np.real(prob.coupled_matrix(th)))
    checked = 0
    for lam in ev[np.abs(ev) >= prob.coupled_floor]:
        assert np.min(np.abs(full - lam)) <= 1e-5 * abs(lam), lam
        checked += 1
    assert checked >= 8


@pytest.mark.parametrize("name", PAPER_CONFIGS)
def test_coupled_loop_without_cross_terms_is_the_cascade(name):
    """With p_coupled made diagonal the coupled loop falls apart: its poles are those of the two SISO
    loops, of T and of H_x (nothing else is in it)."""
    from offline_opt.plant.genplant import _diagonal
    from offline_opt.synthesis.objective import coupled_loop_matrix

    prob = _problem(name)
    th = prob.pack()
    ks = [flt.ss(t).real() for flt, t in zip(prob.filters, prob.split(th))]
    blocks = dict(prob.gp.blocks)
    blocks["p_coupled"] = _diagonal(blocks["p_x"], blocks["p_theta"])  # inputs [u4, u2], outputs [x, theta]
    got = np.sort_complex(np.linalg.eigvals(coupled_loop_matrix(blocks, ks[1], ks[2], ks[3])))
    parts = [np.linalg.eigvals(np.real(prob.loop_matrix(th, i))) for i in range(2)]
    parts += [blocks["T"].poles(), ks[2].poles()]
    want = np.sort_complex(np.concatenate(parts))
    assert got.size == want.size
    for ev in want:  # the slowest (T's, 1e-3 rad/s) are as good as the matrix's norm (~250 rad/s) allows
        assert np.min(np.abs(got - ev)) <= 1e-6 * abs(ev) + 1e-7


@pytest.mark.parametrize("name", PAPER_CONFIGS)
def test_coupled_loop_poles_match_the_sampled_graph(name):
    """The continuous coupled loop against the node graph's sampled loop (sim_model, an independent
    build from the ZOH of the full ISI and the filters' sections), at a rate where one sample of delay
    is small (the poles move by O(1/fs): 1.0 % at 16 kHz, 0.25 % at 64 kHz for this draw): every pole
    between ten times the floor (below it the design plant's tilt regularisation, which the graph does
    not have, moves them) and 20 Hz is found within 1 % (plus 1e-3 rad/s: the sampled loop's slow poles
    crowd within 1e-6 of z = 1, where a clustered pair is good to ~1e-3 rad/s)."""
    from offline_opt.synthesis.objective import si_sos
    from offline_opt.plant.genplant import build_generalized_plant
    from offline_opt.plant.sampled_graph import sampled_graph_poles

    prob = _problem(name)
    th = prob.pack()
    for flt, t in zip(prob.filters, prob.split(th)):
        flt.params = t
    gp = prob.gp
    assert "p_coupled" in gp.blocks and build_generalized_plant  # the plant without design delay
    fs = 65536.0
    sos = si_sos(gp, prob.filters, fs)
    z = sampled_graph_poles(gp.config, sos, fs)
    s = np.log(z[np.abs(z) > 0].astype(complex)) * fs
    ev = np.linalg.eigvals(np.real(prob.coupled_matrix(th)))
    checked = 0
    for lam in ev[(np.abs(ev) >= 10 * prob.coupled_floor) & (np.abs(ev) < 2 * np.pi * 20)]:
        assert np.min(np.abs(s - lam)) <= 0.01 * abs(lam) + 1e-3, lam
        checked += 1
    assert checked >= 5


def test_the_theta_objective_and_held_filters():
    """objective_output = 0 (the SISO comparison's theta design) scores z1: its grid integral equals the
    exact H2 norm of z1, its gradient matches finite differences and is zero for the x loop's filters
    (z1 does not see them); ``fixed`` filters get equal bounds at their values."""
    base = _problem("omnisens", wide=True)
    prob = DesignProblem(base.gp, base.filters, gamma=30.0, f_grid=base.f, constraints=_constraints(base.gp, stability_margin=3e-4),
                         objective_output=0, fixed=(2, 3))
    th = prob.pack()
    J, dJ, _c, _dc = prob.grid(th)
    assert J == pytest.approx(prob.exact(th).h2_sq, rel=2e-3)
    assert J != pytest.approx(base.grid(th, grad=False)[0], rel=0.1)  # not z2's
    assert np.all(np.abs(dJ[prob.slices[2].start:]) <= 1e-10 * np.abs(dJ).max())
    for i in range(prob.slices[1].stop):
        h = 1e-6 * max(1.0, abs(th[i]))
        e = np.zeros_like(th)
        e[i] = h
        fd = (prob.grid(th + e, grad=False)[0] - prob.grid(th - e, grad=False)[0]) / (2 * h)
        assert fd == pytest.approx(dJ[i], rel=1e-4, abs=1e-7 * np.abs(dJ).max())
    bounds = prob.bounds()
    held = range(prob.slices[2].start, th.size)
    assert all(bounds[i] == (th[i], th[i]) for i in held)
    assert bounds[:prob.slices[1].stop] == base.bounds()[:prob.slices[1].stop]


@pytest.mark.parametrize("name", PAPER_CONFIGS)
def test_the_sensitivity_constraint_and_its_gradient(name):
    """g = ln(S_max^2 |1 + K p|^2) per loop and frequency; its Jacobian against finite differences; the
    peaks are 1 / min |1 + K p| of each loop (direct evaluation of K and p)."""
    base = _problem(name)
    prob = DesignProblem(base.gp, base.filters, gamma=30.0, constraints=_constraints(base.gp, stability_margin=3e-4))
    prob.max_sensitivity = 3.0
    th = prob.pack()
    g, dg = prob.sensitivity(th)
    nf = prob.f.size
    for j, (k_index, p_name) in enumerate(((1, "p_theta"), (3, "p_x"))):
        K = prob.filters[k_index].ss(prob.split(th)[k_index]).real().freqresp(prob.f)[0, 0]  # via its state space
        p = prob.gp.blocks[p_name].freqresp(prob.f)[0, 0]
        assert np.allclose(g[j * nf:(j + 1) * nf], np.log(9.0 * np.abs(1 + K * p) ** 2), rtol=1e-8, atol=1e-8)
        assert prob.sensitivity_peaks(th)[j] == pytest.approx(np.max(1 / np.abs(1 + K * p)), rel=1e-8)
    for i in range(th.size):
        h = 1e-6 * max(1.0, abs(th[i]))
        e = np.zeros_like(th)
        e[i] = h
        fd = (prob.sensitivity(th + e)[0] - prob.sensitivity(th - e)[0]) / (2 * h)
        assert np.allclose(fd, dg[:, i], rtol=1e-4, atol=1e-6 * max(1.0, np.abs(dg).max()))


def test_output_power_is_the_grid_h2_integrand_and_the_open_loop_is_p11():
    """DesignProblem.output_power and open_loop_power (behind summary.json's h2_cost_at_nyquist) against grid()
    and against P's own response, on a drawn design."""
    from offline_opt.synthesis.multistart import design_grid

    gp = plant_for("omnisens")
    cons = dataclasses.replace(Constraints.of(gp.config.synthesis), stability_margin=3e-4)
    filters = initial_filters(gp, Orders(K_x=4, K_theta=3, H_x=2, H_theta=3), np.random.default_rng(3), 1)
    prob = DesignProblem(gp, filters, 30.0, f_grid=design_grid(), constraints=cons)
    th = prob.pack()
    pw = prob.output_power(th)
    J, _, c, _ = prob.grid(th, grad=False)
    assert np.isclose(np.sum(prob.quad_w * pw[:, 1]), J, rtol=1e-12)
    assert np.allclose(pw[:, 0] / 30.0**2, c, rtol=1e-12)
    p11 = gp.freqresp(prob.f)[:2, :6]
    assert np.allclose(prob.open_loop_power(), np.sum(np.abs(p11) ** 2, axis=1).T, rtol=1e-12)
    assert not np.allclose(prob.open_loop_power(), pw, rtol=1e-3)  # the loop does act


def test_the_exact_h2_quadrature_from_p_cached_response_equals_the_closed_loop_state_space():
    """DesignProblem.exact falls back to a 4000-point quadrature on these closed loops (their two Lyapunov
    expressions disagree); it takes |T|^2 from P's cached response and the filters' (_power_on) instead of
    LU solves of the closed loop.  Same integrand, same grid: equal to round-off, for both outputs."""
    from offline_opt.statespace import structural_subsystem
    from offline_opt.synthesis.multistart import design_grid
    from offline_opt.synthesis.objective import h2_squared

    gp = plant_for("brs_t360")
    cons = Constraints.of(gp.config.synthesis)
    filters = initial_filters(gp, Orders(K_x=4, K_theta=4, H_x=2, H_theta=2), np.random.default_rng([0, 3]), 3)
    for output in (0, 1):
        prob = DesignProblem(gp, filters, 30.0, f_grid=design_grid(), constraints=cons, objective_output=output)
        th = prob.pack()
        assert prob.abscissa(th) < -prob.margin
        sub = structural_subsystem(prob._scaled_closed_loop(th), [output])
        # A negative rtol: the quadrature, whether or not the two Lyapunov expressions agree.  Whether they do
        # is the BLAS kernel's: with OpenBLAS's Prescott kernels they agree to 1e-3 on this loop (2026-12-18).
        quadrature = -1.0
        by_state_space = h2_squared(sub, 0, rtol=quadrature)
        by_response = h2_squared(sub, 0, rtol=quadrature, power=lambda f: prob._power_on(th, f))
        assert by_state_space[1] == by_response[1] == "quadrature"
        assert np.isclose(by_response[0], by_state_space[0], rtol=1e-6)
        # exact() integrates the same response on the grid refined around the loop's lightly damped poles, unless
        # its Lyapunov expressions agree to 1e-6
        f, refined = prob.scoring_grid(th)
        on_refined = h2_squared(sub, 0, rtol=quadrature, power=lambda ff: prob._power_on(th, ff), f_hz=f)
        scores = prob.exact(th)
        if scores.h2_method == "lyapunov":
            assert h2_squared(sub, 0, rtol=1e-6)[1] == "lyapunov"
        else:
            assert scores.h2_method == on_refined[1] == ("quadrature-refined" if refined.any() else "quadrature")
            assert np.isclose(scores.h2_sq, on_refined[0], rtol=1e-12)
        # the refined grid's points around the lightly damped poles move this loop's integral a little: 1.06e-6
        # with OpenBLAS's Sandybridge and Prescott kernels, which place those poles a few bits elsewhere
        assert np.isclose(scores.h2_sq, by_response[0], rtol=1e-5)
    # the two outputs' integrals differ: the comparison is of the output asked for
    assert not np.isclose(h2_squared(sub, 0)[0], DesignProblem(gp, filters, 30.0, f_grid=design_grid(),
                                                               constraints=cons, objective_output=0).exact(th).h2_sq)


def test_the_refined_quadrature_is_exact_on_a_lightly_damped_pair():
    """||1 / (s^2 + 2 zeta w s + w^2)||_2^2 = 1 / (4 zeta w^3) (the H2 norm of a second-order section: e.g.
    Zhou, Doyle and Glover 1996, sec. 4.4, from the Lyapunov equation).  At zeta = 1e-3 and 21 Hz the resonance
    (half-width 0.1 % in f) is narrower than the fixed grid's 0.6 % spacing: the fixed grid is off by a factor
    two here (by 5 % at 21.3 Hz), the grid refined around the pole (objective.refined_grid) within 1e-5."""
    from offline_opt.synthesis.objective import QUADRATURE_HZ, quadrature_h2_squared, refined_grid

    zeta, w = 1e-3, 2 * np.pi * 21.0
    pole = -zeta * w + 1j * w * np.sqrt(1 - zeta**2)
    exact = 1 / (4 * zeta * w**3)
    power = lambda f: np.abs(1 / ((2j * np.pi * f) ** 2 + 2 * zeta * w * 2j * np.pi * f + w**2)) ** 2
    fixed = quadrature_h2_squared(power(QUADRATURE_HZ), QUADRATURE_HZ)
    f, refined = refined_grid([pole, np.conj(pole)])
    assert refined.sum() > 100
    assert abs(fixed / exact - 1) > 0.5
    assert abs(quadrature_h2_squared(power(f), f) / exact - 1) < 1e-5


def test_the_exact_score_says_how_it_was_obtained():
    from offline_opt.synthesis.multistart import design_grid

    gp = plant_for("omnisens")
    filters = initial_filters(gp, Orders(K_x=4, K_theta=3, H_x=2, H_theta=3), np.random.default_rng([0, 0]), 0)
    prob = DesignProblem(gp, filters, 30.0, f_grid=design_grid())
    scores = prob.exact(prob.pack())
    assert scores.h2_method in ("lyapunov", "quadrature", "quadrature-refined")
    # the H-infinity peak is the accurate response's: no sample of that response on a fine grid exceeds it
    f = np.logspace(-5, 4, 5000)
    pw = prob._closed_loop_power(prob.pack(), f, np.moveaxis(gp.freqresp(f), -1, 0))
    assert np.sqrt(pw[:, 0].max()) <= scores.z1_peak * (1 + 1e-6)


def test_a_peak_refinements_grids_never_evict_the_shared_design_grid():
    """Each peak refinement grows a start's grid, and its loop responses were cached under a new key; past 16
    entries the whole cache was cleared, the design grid's P response (0.1-0.3 s to compute) included."""
    from offline_opt.synthesis import objective
    from offline_opt.synthesis.multistart import design_grid

    gp = plant_for("omnisens")
    shared = objective._grid_response(gp, design_grid())
    for i in range(2 * objective._UNPINNED_MAX + 3):
        objective._grid_response(gp, np.array([1.0 + i, 2.0 + i]))
    assert objective._grid_response(gp, design_grid()) is shared
    assert sum(1 for v in objective._RESPONSES.values() if not v[2]) <= objective._UNPINNED_MAX


def test_the_high_frequency_rule_gradient_matches_finite_differences():
    gp = plant_for("omnisens", "coupled")
    cons = dataclasses.replace(Constraints.of(gp.config.synthesis), hf_ratio=2.0)
    from offline_opt.synthesis.multistart import design_grid

    filters = initial_filters(gp, Orders(K_x=4, K_theta=3, H_x=2, H_theta=3), np.random.default_rng([0, 1]), 1)
    prob = DesignProblem(gp, filters, 30.0, f_grid=design_grid(), constraints=cons)
    th = prob.pack()
    g, dg = prob.rule_constraint(th)
    assert g.size == 2 * len(prob.hf_band_matrix())
    for i in range(0, th.size, 3):
        h = 1e-6 * max(1.0, abs(th[i]))
        e = np.zeros_like(th)
        e[i] = h
        fd = (prob.rule_constraint(th + e)[0] - prob.rule_constraint(th - e)[0]) / (2 * h)
        assert np.allclose(dg[:, i], fd, rtol=1e-4, atol=1e-6), i
