"""Screen, then polish (multistart.synthesise): every start runs a short screen, the best few run on."""
import dataclasses

import numpy as np

from conftest import plant_for
from offline_opt.synthesis import multistart
from offline_opt.synthesis.multistart import Orders, design_grid, polish_count, synthesise
from offline_opt.synthesis.objective import Constraints, DesignProblem

ORDERS = Orders(K_x=4, K_theta=3, H_x=3, H_theta=1)


def _kw(gp, **given):
    # the paper's cascade problem these tests were written on: no high-frequency rule
    cons = dataclasses.replace(Constraints.of(gp.config.synthesis), stability_margin=3e-4, min_damping=0.0,
                               hf_ratio=0.0)
    # seed 7: the starts' screens end at different costs, so the ranking below is of real results
    # (hops=0: every start explores, so the screens and polishes below are of all four)
    return dict(orders=ORDERS, gamma=1e6, starts=4, seed=7, constraints=cons, max_iter=30, screen_iter=2,
                hops=0) | given


def _summary(res):
    return [(r.index, r.feasible, r.polished, r.nit, r.h2_sq, r.theta.tobytes()) for r in res.starts]


def test_the_polished_starts_are_the_best_screens_and_only_get_better():
    gp = plant_for("omnisens")
    screen = synthesise(gp, **_kw(gp, polish=0))  # the screens alone
    both = synthesise(gp, **_kw(gp, polish=2))
    assert not any(r.polished for r in screen.starts)
    kw = _kw(gp)
    ranked = sorted(screen.starts, key=lambda r: multistart._rank(r, kw["constraints"], kw["gamma"]))
    assert [r.index for r in both.starts if r.polished] == sorted(r.index for r in ranked[:2])
    for s, b in zip(screen.starts, both.starts):
        if b.polished:
            assert b.nit > s.nit  # the screen's iterations and the polish's, counted together
            assert s.feasible <= b.feasible
            # (that the better of screen and polish is kept is _merged's rule, tested on its own below)
            # what it reports is what its filters score (the polish's filters, not the screen's)
            prob = DesignProblem(gp, b.filters, gamma=1e6, f_grid=design_grid(), constraints=_kw(gp)["constraints"])
            assert np.array_equal(prob.pack(), b.theta)
        else:
            assert (b.h2_sq, b.theta.tobytes(), b.nit) == (s.h2_sq, s.theta.tobytes(), s.nit)


def test_the_merge_keeps_the_better_of_screen_and_polish_and_counts_both():
    """multistart._merged on made-up results: a feasible polish replaces the screen only if it is no worse; an
    infeasible one never replaces a feasible screen; the iterations, evaluations and time of both are counted."""
    gp = plant_for("omnisens")
    (r,) = synthesise(gp, **_kw(gp, starts=1, screen_iter=1, polish=0, max_iter=1, hops=0)).starts
    screen = dataclasses.replace(r, feasible=True, h2_sq=10.0, nit=3, nfev=5, wall_s=1.0, theta=np.zeros(2))
    better = dataclasses.replace(r, feasible=True, h2_sq=9.0, nit=7, nfev=11, wall_s=2.0, theta=np.ones(2))
    worse = dataclasses.replace(better, h2_sq=11.0)
    infeasible = dataclasses.replace(better, feasible=False, h2_sq=1.0)
    merged = multistart._merged(screen, better)
    assert merged.h2_sq == 9.0 and (merged.nit, merged.nfev, merged.wall_s) == (10, 16, 3.0) and merged.polished
    assert multistart._merged(screen, worse).h2_sq == 10.0
    assert multistart._merged(screen, infeasible).h2_sq == 10.0
    assert multistart._merged(dataclasses.replace(screen, feasible=False), worse).h2_sq == 11.0


def test_a_polish_lowers_the_cost_of_a_screen_stopped_far_from_its_optimum():
    """A screen of one iteration is far from any optimum, on any machine's arithmetic: of the two best of three
    such screens, polished with 30 iterations each, at least one ends below half its screen's cost.  (Which screens a polish
    moves, and how far, is a property of the path, not of the search: another BLAS kernel gives another path,
    and on the plant with the noise fits to 512 Hz one of seed 0's two draws, at 1.4e9, did not move under
    OpenBLAS's Haswell kernels while SLSQP worked on theta itself; on its scaled variables, STEP_SCALE, it moves
    under Haswell, Sandybridge and Prescott, 2026-12-25, so the test is no longer an expected failure.)"""
    gp = plant_for("omnisens")
    screen = synthesise(gp, **_kw(gp, starts=3, screen_iter=1, polish=0, seed=0, hops=0))
    both = synthesise(gp, **_kw(gp, starts=3, screen_iter=1, polish=2, seed=0, max_iter=31, hops=0))
    pairs = [(screen.starts[r.index], r) for r in both.starts if r.polished]
    assert len(pairs) == 2 and all(b.feasible <= p.feasible for b, p in pairs)
    assert any(p.feasible and p.h2_sq < 0.5 * b.h2_sq for b, p in pairs), [(b.h2_sq, p.h2_sq) for b, p in pairs]


def test_screen_and_polish_give_the_same_starts_on_one_and_on_two_processes():
    gp = plant_for("omnisens")
    assert _summary(synthesise(gp, jobs=1, **_kw(gp))) == _summary(synthesise(gp, jobs=2, **_kw(gp)))


def test_a_screen_as_long_as_the_run_is_no_screen():
    gp = plant_for("omnisens")
    kw = _kw(gp, starts=2, max_iter=3, screen_iter=3)
    assert _summary(synthesise(gp, **kw)) == _summary(synthesise(gp, **{**kw, "screen_iter": None}))


def test_polish_count():
    assert [polish_count(n) for n in (1, 2, 4, 10, 30)] == [1, 2, 2, 2, 6]
