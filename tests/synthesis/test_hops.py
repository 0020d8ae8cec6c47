"""Explore, then hop (multistart.synthesise): the hops' starts, their seeds, and the rooms the search keeps."""
import dataclasses

import numpy as np
import pytest

from conftest import plant_for
from offline_opt.synthesis import multistart, warm_start
from offline_opt.synthesis.multistart import (HOP_SPREAD, RULE_ROOM, Orders, explore_count, hop_filters, perturbed_filters,
                                              problem_for, synthesise)
from offline_opt.synthesis.objective import Constraints
from offline_opt.synthesis.tunable import TunableFilter

F = np.logspace(-4, 2, 60)


@pytest.fixture(scope="module")
def omnisens_design_plant():
    """OmniSens' design plant at 1024 Hz, as `etiso optimize` makes it (with the design delay)."""
    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import design_plants

    return design_plants(load_configuration("omnisens"), 1024.0)[0]


def _k():
    # two real poles, a complex pair of zeta 0.3 and two zeros: every kind of root a loop filter has
    wn = 2 * np.pi * 40.0
    pair = wn * (-0.3 + 1j * np.sqrt(1 - 0.3**2))
    return TunableFilter.from_zpk("K", [-2 * np.pi * 3.0, -2 * np.pi * 5.0],
                                  [-2 * np.pi * 0.1, -2 * np.pi * 0.5, pair, np.conj(pair)], 7.0)


def _h():
    return TunableFilter.blend_from_poles([-2 * np.pi * 1e-3, complex(-0.01, 0.012), complex(-0.01, -0.012)],
                                          zeros_at_origin=2)


def test_a_perturbation_of_no_spread_is_the_same_filter_and_any_spread_keeps_its_structure():
    k, h = _k(), _h()
    same = perturbed_filters([h, k], np.random.default_rng(0), 0.0)
    for before, after in zip((h, k), same):
        assert np.allclose(after.response(after.params, F), before.response(before.params, F), rtol=1e-9)
    for seed in range(5):
        moved_h, moved_k = perturbed_filters([h, k], np.random.default_rng(seed), HOP_SPREAD)
        for before, after in ((h, moved_h), (k, moved_k)):
            assert (after.kind, after.n_real, after.n_pairs) == (before.kind, before.n_real, before.n_pairs)
        # a blend stays complementary: H(0) = 0 and H(inf) = 1
        r = moved_h.response(moved_h.params, [1e-9, 1e9])
        assert abs(r[0]) < 1e-6 and abs(r[1] - 1) < 1e-6


def test_a_loop_filters_roots_move_by_factors_near_one_and_a_pair_keeps_its_damping():
    k = _k()
    z0, p0, g0 = k.zpk()
    z1, p1, g1 = perturbed_filters([k], np.random.default_rng(3), HOP_SPREAD)[0].zpk()
    bound = np.exp(5 * HOP_SPREAD)  # five standard deviations
    for before, after in ((z0, z1), (p0, p1)):
        before, after = np.sort_complex(before), np.sort_complex(after)
        ratio = np.abs(after) / np.abs(before)
        assert np.all((ratio < bound) & (ratio > 1 / bound)) and not np.allclose(ratio, 1.0)
        # the angle of every root (so a pair's damping ratio) is kept
        assert np.allclose(np.sort(np.abs(np.angle(after))), np.sort(np.abs(np.angle(before))), atol=1e-7)
    # the gain moves too, by a factor within the same bound (seed 3: the draw is fixed, so is its factor)
    assert 1e-6 < abs(np.log(g1 / g0)) < np.log(bound)


def test_a_hop_around_the_shipped_design_begins_on_a_loop_that_holds_the_margin(omnisens_design_plant):
    """The shipped OmniSens design sits on the stability margin (abscissa -3.03e-4 against 3e-4): a move of
    its modal parameters by 1 % left every draw unstable; moves of its roots, redrawn, hold the margin."""
    gp = omnisens_design_plant
    sp = gp.config.synthesis
    centre = warm_start.shipped_start("omnisens", Orders(**dataclasses.asdict(sp.orders)))
    cons = Constraints.of(sp, fs=1024.0)
    for seed in range(3):
        filters = hop_filters(gp, sp.gamma_theta, cons, centre, np.random.default_rng([0, seed]))
        problem = problem_for(gp, sp.gamma_theta, cons, filters)
        assert problem.abscissa(problem.pack()) < -problem.margin
        assert not np.array_equal(problem.pack(), problem_for(gp, sp.gamma_theta, cons, centre).pack())


def test_explore_count():
    assert [explore_count(n) for n in (1, 2, 3, 4, 9, 30)] == [1, 2, 2, 2, 3, 10]


def test_hops_are_the_last_starts_seeded_by_their_index_on_one_and_on_two_processes():
    gp = plant_for("omnisens")
    cons = dataclasses.replace(Constraints.of(gp.config.synthesis), stability_margin=3e-4, min_damping=0.0,
                               hf_ratio=0.0)
    kw = dict(orders=Orders(K_x=4, K_theta=3, H_x=3, H_theta=1), gamma=1e6, starts=4, seed=7, constraints=cons,
              max_iter=4, screen_iter=2)
    one, two = synthesise(gp, jobs=1, **kw), synthesise(gp, jobs=2, **kw)
    summary = lambda res: [(r.index, r.origin, r.feasible, r.h2_sq, r.theta.tobytes()) for r in res.starts]
    assert summary(one) == summary(two)
    assert [r.origin for r in one.starts] == ["drawn", "drawn", "hop", "hop"] and one.hops == one.starts[2:]
    assert all(np.isfinite(r.h2_sq) for r in one.hops)  # the comparison is of real results
    assert one.hops[0].theta.tobytes() != one.hops[1].theta.tobytes()  # each hop its own draw
    # the hops begin next to the best explorer, so they end nearer to it than the worst explorer does
    explorers = [r.h2_sq for r in one.starts[:2]]
    assert all(r.h2_sq < max(explorers) for r in one.hops) or explorers[0] == explorers[1]


def test_a_design_on_the_rules_bound_is_outside_it_as_the_search_holds_it(omnisens_design_plant):
    """The search keeps RULE_ROOM inside the high-frequency rule: a design exactly on the bound (the shipped
    OmniSens design, the rule's bound set to its own worst band) is outside it for the local search, which so
    ends inside the bound rather than on it."""
    gp = omnisens_design_plant
    sp = gp.config.synthesis
    centre = warm_start.shipped_start("omnisens", Orders(**dataclasses.asdict(sp.orders)))
    shipped = Constraints.of(sp, fs=1024.0)
    theta = problem_for(gp, sp.gamma_theta, shipped, centre).pack()
    worst = float(np.max(problem_for(gp, sp.gamma_theta, shipped, centre).rule_ratios(theta, "hf")))
    assert worst < shipped.hf_ratio * RULE_ROOM * (1 + 1e-3)  # the shipped design lies inside the room
    problem = problem_for(gp, sp.gamma_theta, dataclasses.replace(shipped, hf_ratio=worst), centre)
    on_bound = -float(np.min(problem.rule_constraint(theta, "hf")[0]))  # its violation of the bound itself
    assert abs(on_bound) < 1e-9
    search = multistart._LocalSearch(problem, theta, max_iter=1)
    # the room, -2 ln(RULE_ROOM) = 0.020, is counted against it
    assert search._violation(theta, 1.0) == pytest.approx(-multistart.RULE_ROOM_LOG, abs=1e-9)


def test_a_local_search_from_a_design_on_its_room_never_ends_above_it():
    """A shipped design was polished onto the room of the high-frequency rule and sits on it to SLSQP's
    tolerance (omnisens_chain's: a violation of 5.6e-7 under Haswell, 2026-12-25).  The search ranks its
    iterates by (violation, cost), so without VIOLATION_TOLERANCE the first iterate strictly inside the room
    beat the start at any cost: polishing omnisens_chain's best design (23.87) that way ended at 93.3.  A
    local search from it keeps it, or something of lower cost that holds the rooms as well."""
    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import design_plants

    gp = design_plants(load_configuration("omnisens_chain"), 1024.0)[0]
    sp = gp.config.synthesis
    centre = warm_start.shipped_start("omnisens_chain", Orders(**dataclasses.asdict(sp.orders)))
    problem = problem_for(gp, sp.gamma_theta, Constraints.of(sp, fs=1024.0), centre)
    theta = problem.pack()
    search = multistart._LocalSearch(problem, theta, max_iter=25)
    scale = (problem.gamma / search.gamma_grid) ** 2  # the H-infinity grid bound as _round holds it
    search._round()
    assert search._violation(search.theta, scale) == 0.0
    assert search.evals.grid(search.theta)[0] <= search.evals.grid(theta)[0]


def test_a_loop_drawn_with_two_low_poles_boosts_below_its_crossover_and_crosses_where_asked():
    p = lambda f: 1.0 / (2j * np.pi * f) ** 2  # the unit-inertia plant above the platform modes
    rng = np.random.default_rng(0)
    k = multistart._k_initial(4, 10.0, 0.05, p, rng, jitter=0.0, low_poles=2)
    poles_hz = np.sort(k.pole_frequencies_rad_s()) / (2 * np.pi)
    assert k.order == 4 and np.sum(poles_hz < 0.5 + 1e-9) == 2 and poles_hz[0] == pytest.approx(0.05)
    assert abs(k.response(k.params, [10.0])[0] * p(10.0)) == pytest.approx(1.0, rel=1e-9)
    # slope of the loop at its crossover about -1 (three zeros below it against the two low poles)
    gain = lambda f: abs(k.response(k.params, [f])[0] * p(f))
    slope = np.log(gain(10.0 * 1.01) / gain(10.0 / 1.01)) / np.log(1.01**2)
    assert -1.6 < slope < -0.6
