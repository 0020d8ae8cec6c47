"""The order sweep's rule (offline_opt.synthesis.order_sweep), on a synthesis stand-in whose cost is a known function
of the orders: raise the filter whose raise helps most, stop below a 2 % improvement, raise on while
nothing is feasible."""
import dataclasses
import subprocess

import numpy as np

import pytest

from offline_opt.synthesis import order_sweep
from offline_opt.synthesis.multistart import Orders


class _Fake:
    def __init__(self, cost_of):
        self.cost_of, self.calls = cost_of, []

    def __call__(self, gp, orders, gamma, **kw):
        self.calls.append(orders)
        cost = self.cost_of(orders)
        best = None if cost is None else type("B", (), {"cost": cost})()
        start = type("S", (), {"feasible": cost is not None})()
        return type("R", (), {"best": best, "starts": [start] * kw["starts"]})()


def _run(monkeypatch, cost_of, **kw):
    fake = _Fake(cost_of)
    monkeypatch.setattr(order_sweep, "synthesise", fake)
    chosen, history = order_sweep.sweep_orders(None, 30.0, sampled=None, starts=2, **kw)
    return chosen, history, fake


def test_the_sweep_raises_the_best_filter_and_stops_below_two_percent(monkeypatch):
    # K_x is worth raising up to 5 (10 % a step), K_theta once (5 %), the blends never (1 %).
    def cost(o):
        return 100.0 * 0.9 ** min(o.K_x - 2, 3) * 0.95 ** min(o.K_theta - 2, 1) * 0.99 ** (o.H_x + o.H_theta - 2)

    chosen, history, _ = _run(monkeypatch, cost)
    assert chosen == Orders(K_x=5, K_theta=3, H_x=1, H_theta=1)
    assert history[0].raised == "start" and history[0].orders == order_sweep.MINIMAL
    assert len(history) == 1 + 4 * 6  # six rounds of four trials; the last two found nothing worth 2 %


def test_nothing_feasible_at_first_raises_on_until_something_is(monkeypatch):
    def cost(o):
        return None if o.K_x + o.K_theta < 6 else 50.0

    chosen, history, _ = _run(monkeypatch, cost)
    assert chosen.K_x + chosen.K_theta == 6
    assert all(s.cost == float("inf") for s in history[:5])


def test_the_ceiling_ends_the_sweep(monkeypatch):
    chosen, _history, fake = _run(monkeypatch, lambda o: 100.0 / sum(dataclasses.astuple(o)), max_order=3)
    assert max(dataclasses.astuple(chosen)) <= 3
    assert all(max(dataclasses.astuple(o)) <= 3 for o in fake.calls)


@pytest.mark.parametrize("command,name", [("sweep", "sweep.json"), ("siso-mimo", "siso_mimo.json")])
def test_the_design_studies_refuse_to_overwrite(tmp_path, etiso, command, name):
    target = tmp_path / name
    target.write_text("{}")
    out = str(target) if command == "sweep" else str(tmp_path)
    res = subprocess.run(etiso + [command, "omnisens", "--out", out], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert "already exist" in res.stderr and "--force" in res.stderr and "Traceback" not in res.stderr
    assert target.read_text() == "{}"


def test_one_raise_that_does_not_pay_does_not_end_the_sweep(monkeypatch):
    # Raising K_x once is worthless (a poor local optimum), twice is worth 30 %: the sweep looks past it.
    def cost(o):
        return {2: 100.0, 3: 100.0}.get(o.K_x, 70.0) * (1.0 + 0.001 * (o.K_theta + o.H_x + o.H_theta))

    chosen, _history, _ = _run(monkeypatch, cost)
    assert chosen.K_x >= 4


def test_with_tol_1_a_feasible_design_still_beats_an_infeasible_start(monkeypatch):
    """A real `etiso sweep --tol 1.0` kept its infeasible start (inf * (1 - 1) is nan, so no raise ever
    counted as better) while a raise of K_x had cost 41.5: the chosen orders had no design at all."""
    def cost(o):
        return None if o.K_x < 3 else 40.0 - o.K_theta

    chosen, history, _ = _run(monkeypatch, cost, tol=1.0)
    assert history[0].cost == float("inf") and chosen.K_x >= 3


def check_sweep_json(s: dict) -> None:
    """What an `etiso sweep` JSON must hold (tests/cli/test_readme_commands.py runs both README sweeps): every
    trial one filter's order above a trial before it and, from a feasible one, no dearer (order
    continuation); the chosen orders a feasible trial's, no trial cheaper than it by more than ``tol``."""
    trials = s["trials"]
    assert trials[0]["raised"] == "start" and trials[0]["orders"] == dataclasses.asdict(order_sweep.MINIMAL)
    seen = [trials[0]]
    for t in trials[1:]:
        parents = [p for p in seen if sum(t["orders"][k] - p["orders"][k] for k in p["orders"]) == 1
                   and t["orders"][t["raised"]] == p["orders"][t["raised"]] + 1]
        assert parents, t
        parent = parents[-1]
        if parent["h2_cost"] is not None:
            assert t["h2_cost"] is not None and t["h2_cost"] <= parent["h2_cost"], (t, parent)
        seen.append(t)
    feasible = [t for t in trials if t["h2_cost"] is not None]
    assert feasible and all(t["feasible"] >= 1 or t["inherited"] for t in feasible)
    chosen = [t for t in feasible if t["orders"] == s["chosen"]]
    assert chosen, (s["chosen"], "is not a feasible trial's")
    # no trial beat the chosen cost by more than tol: it would have been chosen in its round
    assert min(t["h2_cost"] for t in feasible) >= chosen[0]["h2_cost"] * (1 - s["tol"]) * (1 - 1e-12)


def check_siso_mimo_json(m: dict, out_dir) -> None:
    """What an `etiso siso-mimo` run must leave (run by tests/cli/test_readme_commands.py): both designs'
    figures, consistent between the per-start lists and the summary; the joint design meets the theta bound."""
    assert list(m["designs"]) == ["SISO", "MIMO"]
    siso, mimo = m["designs"]["SISO"], m["designs"]["MIMO"]
    assert len(m["siso_per_start"]) == len(m["mimo_costs_per_start"]) == m["starts"]
    feasible_siso = [r for r in m["siso_per_start"] if r["feasible"]]
    best_theta = min(feasible_siso, key=lambda r: r["theta_cost"])  # the SISO design is the best theta loop
    assert best_theta["x_cost"] == pytest.approx(siso["x_h2_cost"])
    assert best_theta["theta_cost"] == pytest.approx(siso["theta_h2_cost"])
    assert len(m["mimo_origin_per_start"]) == m["starts"]
    mimo_costs = [c for c, ok in zip(m["mimo_costs_per_start"], m["mimo_feasible_per_start"]) if ok]
    assert mimo_costs and min(mimo_costs) == pytest.approx(mimo["x_h2_cost"])
    assert mimo["hinf_theta"] <= m["gamma_theta"]
    for d in (siso, mimo):
        assert all(0 < v < 1e-5 for v in (*d["theta_rms_rad"].values(), *d["x_rms_m"].values()))
    assert (out_dir / "siso_mimo.png").stat().st_size > 10_000


class _FakeWithFilters(_Fake):
    """A search that finds worse designs at higher orders (cost grows with the total order), as a poor local
    search can; its best carries filters, so the sweep can continue from them."""

    def __call__(self, gp, orders, gamma, **kw):
        from offline_opt.synthesis.tunable import TunableFilter

        self.calls.append((orders, kw.get("warm")))
        cost = self.cost_of(orders)
        filters = [TunableFilter.from_zpk("K", [], [-1.0 - i for i in range(n)], 1.0)
                   for name, n in zip(("H_theta", "K_theta", "H_x", "K_x"), orders.in_contract_order())]
        best = type("B", (), {"cost": cost, "filters": filters})()
        start = type("S", (), {"feasible": True})()
        return type("R", (), {"best": best, "starts": [start] * kw["starts"]})()


def test_with_continuation_a_raise_never_costs_more_and_the_path_is_monotone(monkeypatch):
    """A raise starts from the lower design (warm starts passed to the synthesis), and where the search ends
    worse, the lower design embedded is kept: the costs along the sweep's path never rise."""
    fake = _FakeWithFilters(lambda o: 100.0 + 5.0 * (o.total - order_sweep.MINIMAL.total) - 30.0 * (o.K_x == 3))
    monkeypatch.setattr(order_sweep, "synthesise", fake)
    chosen, history = order_sweep.sweep_orders(None, 30.0, sampled=None, starts=3)
    assert chosen == Orders(K_x=3, K_theta=2, H_x=1, H_theta=1)  # the one raise that pays
    assert all(warm is not None and len(warm) == 3 for _o, warm in fake.calls[1:])
    by_orders = {s.orders: s for s in history}
    for s in history[1:]:
        parent = next(p for p in history if p.orders.total == s.orders.total - 1
                      and all(getattr(s.orders, n) >= getattr(p.orders, n) for n in ("K_x", "K_theta", "H_x", "H_theta")))
        assert s.cost <= parent.cost, (s.orders, s.cost, parent.cost)
        assert s.inherited == (fake.cost_of(s.orders) > parent.cost)
        assert [f.order for f in s.filters] == s.orders.in_contract_order()
    assert by_orders[Orders(K_x=3, K_theta=2, H_x=1, H_theta=1)].cost == 75.0  # 100 + 5 - 30


@pytest.mark.slow
def test_the_embedded_lower_design_has_exactly_the_lower_cost():
    """On the BRS-T360 design plant: the design of `etiso optimize brs_t360 --starts 1` (feasible, a stable
    loop) and the same design raised by one in each filter (a zero-residue mode) score the same exact H2
    cost and H-infinity norm."""
    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import design_plants
    from offline_opt.synthesis.multistart import problem_for, raised_filters, synthesise
    from offline_opt.synthesis.objective import Constraints

    sp = load_configuration("brs_t360").synthesis
    gp, _physical = design_plants(load_configuration("brs_t360"), 1024.0)
    res = synthesise(gp, Orders(**dataclasses.asdict(sp.orders)), sp.gamma_theta, starts=1, seed=0,
                     constraints=Constraints.of(sp), max_iter=sp.max_iter)
    assert res.best is not None
    filters = res.filters
    base = problem_for(gp, sp.gamma_theta, Constraints.of(sp), filters)
    ref = base.exact(base.pack())
    assert np.isfinite(ref.h2_sq)
    for name in ("H_theta", "K_theta", "H_x", "K_x"):
        up = problem_for(gp, sp.gamma_theta, Constraints.of(sp), raised_filters(filters, name))
        got = up.exact(up.pack())
        assert got.h2_sq == pytest.approx(ref.h2_sq, rel=1e-8), name
        assert got.z1_peak == pytest.approx(ref.z1_peak, rel=1e-6), name
