"""The synthesis driver: what it returns is what it scored."""
import dataclasses

import numpy as np

from conftest import plant_for
from offline_opt.synthesis.objective import Constraints, DesignProblem
from offline_opt.synthesis.multistart import Orders, design_grid, synthesise


def _constraints(gp, **given):
    """The constraints these tests were written with: the configuration's sensitivity bound and coupled damping
    cone, a margin and no damping cone unless given, no high-frequency rule unless given."""
    cfg = getattr(gp, "config", None)  # a generic plant has none: no bound, no cone
    base = Constraints.of(cfg.synthesis) if cfg is not None else Constraints()
    return dataclasses.replace(base, stability_margin=given.pop("stability_margin", 1e-4),
                               min_damping=given.pop("min_damping", 0.0), hf_ratio=given.pop("hf_ratio", 0.0),
                               **given)


def test_every_start_carries_the_filters_it_was_scored_with():
    """Starts draw their own filter structure (zeros at the origin, real or complex poles): the best
    start's theta on start 0's templates is another filter (a BRS-T360 design passed its own sampled
    check and failed the export's, stop 8 of this project)."""
    gp = plant_for("omnisens")
    orders = Orders(K_x=4, K_theta=3, H_x=3, H_theta=1)
    res = synthesise(gp, orders, gamma=1e6, starts=3, jobs=1, seed=4, max_iter=1, hops=0,
                     constraints=_constraints(gp, stability_margin=3e-4))
    # Seed 4, one iteration: starts 1 and 2 end on stable loops, start 0 (drawn once, unstable: +1.2) on an
    # unstable one, which must then carry no finite cost and not be feasible.  With three iterations SLSQP on
    # its scaled variables (STEP_SCALE) stabilises start 0 too.
    finite = [r for r in res.starts if np.isfinite(r.h2_sq)]
    assert len(finite) == 2 and res.best is not None and res.best in finite
    for r in res.starts:
        assert r.filters is not None
        prob = DesignProblem(gp, r.filters, gamma=1e6, f_grid=design_grid(), constraints=_constraints(gp, stability_margin=3e-4))
        assert np.array_equal(prob.pack(), r.theta)
        exact = prob.exact(r.theta).h2_sq
        if r in finite:
            assert np.isclose(exact, r.h2_sq, rtol=1e-9)
        else:
            assert not np.isfinite(exact) and not r.feasible and r.abscissa > 0
    assert res.filters is res.best.filters and res.best.h2_sq == min(r.h2_sq for r in finite)


def test_a_start_with_the_sensitivity_bound_survives_peak_refinement():
    """The refinement adds frequencies to the grid between SLSQP rounds; every constraint must grow with it
    (a cached sensitivity constraint of the old size once broke the second round)."""
    from offline_opt.synthesis.multistart import initial_filters, optimise_start

    gp = plant_for("omnisens")
    orders = Orders(K_x=4, K_theta=3, H_x=3, H_theta=1)
    # the configuration's own coupled cone takes another path, unrefined: this start holds none beyond min_damping
    prob = DesignProblem(gp, initial_filters(gp, orders, np.random.default_rng(0), 0), gamma=2.0,
                         f_grid=design_grid(), constraints=_constraints(gp, stability_margin=3e-4, max_sensitivity=3.0,
                                                                        coupled_min_damping=0.0))
    n0 = prob.f.size
    res = optimise_start(prob, prob.pack(), 0, max_iter=5)
    assert res.peak_refinements >= 1  # the grid missed the exact peak at least once and was refined
    assert prob.f.size == n0  # on the search's own copy of the problem
    assert np.all(np.isfinite(res.theta)) and len(res.sensitivity_peaks) == 2
