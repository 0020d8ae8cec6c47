"""The order sweep's rule (offline_opt.synthesis.order_sweep), on a synthesis stand-in whose cost is a known function
of the orders: raise the filter whose raise helps most, stop below a 2 % improvement, raise on while
nothing is feasible."""
import dataclasses
import subprocess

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


@pytest.mark.slow
def test_a_real_sweep_chooses_orders_it_ran_and_found_feasible(tmp_path, etiso, env):
    """`etiso sweep brs_t360` for real, one start per trial and a 50 % bar (a minute here): the JSON lists every
    trial, each one filter's order above a trial before it; the chosen orders are a feasible trial's, the
    cheapest of the trials that cleared the bar."""
    import json

    out = tmp_path / "sweep.json"
    res = subprocess.run(etiso + ["sweep", "brs_t360", "--starts", "1", "--tol", "0.5", "--out", str(out)],
                         capture_output=True, text=True, env=env, timeout=1200)
    assert res.returncode == 0, res.stderr
    s = json.loads(out.read_text())
    trials = s["trials"]
    assert trials[0]["raised"] == "start" and trials[0]["orders"] == dataclasses.asdict(order_sweep.MINIMAL)
    seen = [trials[0]["orders"]]
    for t in trials[1:]:
        parents = [o for o in seen if sum(t["orders"][k] - o[k] for k in o) == 1
                   and t["orders"][t["raised"]] == o[t["raised"]] + 1]
        assert parents, t
        seen.append(t["orders"])
    feasible = [t for t in trials if t["h2_cost"] is not None]
    assert feasible and all(t["feasible"] >= 1 for t in feasible)
    chosen = [t for t in feasible if t["orders"] == s["chosen"]]
    assert chosen, (s["chosen"], "is not a feasible trial's")
    assert s["chosen"] in [t["orders"] for t in feasible]
    assert chosen[0]["h2_cost"] <= 2 * min(t["h2_cost"] for t in feasible)  # within the 50 % bar of the best


@pytest.mark.slow
def test_a_real_siso_mimo_comparison_runs_both_designs(tmp_path, etiso, env):
    """`etiso siso-mimo brs_t360` for real (one start each): both designs' figures, consistent between the
    per-start lists and the summary; the joint (MIMO) design meets the theta bound."""
    import json

    res = subprocess.run(etiso + ["siso-mimo", "brs_t360", "--starts", "1", "--out", str(tmp_path)],
                         capture_output=True, text=True, env=env, timeout=1200)
    assert res.returncode == 0, res.stderr
    m = json.loads((tmp_path / "siso_mimo.json").read_text())
    assert list(m["designs"]) == ["SISO", "MIMO"] and m["starts"] == 1 and m["gamma_theta"] == 30.0
    siso, mimo = m["designs"]["SISO"], m["designs"]["MIMO"]
    (per_start,) = m["siso_per_start"]
    assert per_start["feasible"] and per_start["x_cost"] == siso["x_h2_cost"]
    assert m["mimo_feasible_per_start"] == [True] and m["mimo_costs_per_start"] == [mimo["x_h2_cost"]]
    assert mimo["hinf_theta"] <= m["gamma_theta"]  # the joint design holds the bound ...
    assert mimo["x_h2_cost"] < siso["x_h2_cost"]  # ... and, this seed, a lower x cost than the sequential one
    for d in (siso, mimo):
        assert all(0 < v < 1e-5 for v in (*d["theta_rms_rad"].values(), *d["x_rms_m"].values()))
    assert (tmp_path / "siso_mimo.png").stat().st_size > 10_000
