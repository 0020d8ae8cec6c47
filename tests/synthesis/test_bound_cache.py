"""The bounds' disk cache (offline_opt.synthesis.bound_cache): a hit returns what was computed, a change of any
input is a miss, a bad entry is computed again and said."""
import numpy as np
import pytest

from conftest import plant_for
from offline_opt.statespace import StateSpace
from offline_opt.synthesis import bound_cache, riccati


@pytest.fixture()
def counted(monkeypatch, tmp_path):
    """The Riccati bounds replaced by counters (the real ones take 13-64 s and are tested in test_riccati.py);
    a fresh cache folder."""
    monkeypatch.setenv("ETISO_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("ETISO_NO_CACHE", raising=False)
    calls = []

    def full_order_h2(gp, delay_s=0.0):
        calls.append(("full", delay_s))
        return {"h2_cost": float(np.sum(gp.ss.A)) + delay_s, "residual": 1e-40}

    def x_loop_h2(gp, filters, delay_s=0.0):
        calls.append(("x_loop", delay_s))
        return {"h2_cost": float(filters[1].D[0, 0])}

    monkeypatch.setattr(riccati, "full_order_h2", full_order_h2)
    monkeypatch.setattr(riccati, "x_loop_h2", x_loop_h2)
    return calls, tmp_path


def _filters(k_theta_gain: float):
    one = StateSpace(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]]))
    gain = StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[k_theta_gain]]))
    return [one, gain, one, one]


def test_a_second_design_on_the_same_plant_reads_the_plant_bounds_back(counted):
    calls, root = counted
    gp = plant_for("brs_t360")
    first = bound_cache.design_bounds(gp, gp, _filters(2.0), 1e-3, jobs=1)
    assert len(calls) == 3 and not any(cached for _, _, cached in first.values())
    assert len(list((root / "bounds").glob("*.json"))) == 3
    again = bound_cache.design_bounds(gp, gp, _filters(2.0), 1e-3, jobs=1)
    assert len(calls) == 3 and all(cached for _, _, cached in again.values())
    assert {k: v[0] for k, v in again.items()} == {k: v[0] for k, v in first.items()}
    # another theta loop: the x loop's bound again, the plant's two from the cache
    other = bound_cache.design_bounds(gp, gp, _filters(3.0), 1e-3, jobs=1)
    assert calls[3:] == [("x_loop", 1e-3)] and other["x_loop"][0]["h2_cost"] == 3.0
    assert other["full"][2] and other["no_delay"][2]
    # another delay: the delayed plant's and the x loop's bounds again, not the physical plant's
    bound_cache.design_bounds(gp, gp, _filters(3.0), 2e-3, jobs=1)
    assert sorted(calls[4:]) == [("full", 2e-3), ("x_loop", 2e-3)]


def test_an_unreadable_entry_is_computed_again_and_said(counted, capsys):
    calls, root = counted
    gp = plant_for("brs_t360")
    bound_cache.design_bounds(gp, gp, _filters(2.0), 1e-3, jobs=1)
    for path in (root / "bounds").glob("full-*.json"):
        path.write_text('{"kind": "full", "val')  # a write cut short by hand
    out = bound_cache.design_bounds(gp, gp, _filters(2.0), 1e-3, jobs=1)
    assert calls[3:] == [("full", 1e-3)] and not out["full"][2] and out["x_loop"][2]
    assert "unreadable" in capsys.readouterr().err
    assert bound_cache.design_bounds(gp, gp, _filters(2.0), 1e-3, jobs=1)["full"][2]  # and written back whole


def test_no_cache_when_turned_off(counted, monkeypatch):
    calls, root = counted
    monkeypatch.setenv("ETISO_NO_CACHE", "1")
    gp = plant_for("brs_t360")
    bound_cache.design_bounds(gp, gp, _filters(2.0), 1e-3, jobs=1)
    bound_cache.design_bounds(gp, gp, _filters(2.0), 1e-3, jobs=1)
    assert len(calls) == 6 and not (root / "bounds").exists()


def test_the_bounds_key_covers_the_whole_package():
    """A bound depends on riccati, sampled_bound, statespace, genplant and the models: its key hashes every file
    of the package (it once hashed bound_cache.py and riccati.py alone).  Unlike a fit, which reads only a
    table of values, a bound calls the plant's own methods, which no import statement of riccati shows."""
    from offline_opt.plant import fit_cache
    from offline_opt.synthesis import bound_cache

    assert bound_cache._code_digest() == fit_cache._code_digest()


def _forked_full_order_h2(gp, delay_s=0.0):
    """The counters' stand-ins at module level: the forked pool pickles its jobs, a local function would not go."""
    return {"h2_cost": float(np.sum(gp.ss.A)) + delay_s, "residual": 1e-40}


def _forked_x_loop_h2(gp, filters, delay_s=0.0):
    return {"h2_cost": float(filters[1].D[0, 0])}


def _failing_x_loop_h2(gp, filters, delay_s=0.0):
    raise ValueError("no stabilising solution")


def test_the_forked_path_gives_what_one_process_gives_fills_the_cache_and_carries_errors(counted, monkeypatch,
                                                                                          tmp_path):
    """jobs=2: the bounds not in the cache run in forked processes; the results and the cache are those of one
    process, and a bound that fails there says why."""
    _calls, root = counted
    monkeypatch.setattr(riccati, "full_order_h2", _forked_full_order_h2)
    monkeypatch.setattr(riccati, "x_loop_h2", _forked_x_loop_h2)
    gp = plant_for("brs_t360")
    forked = bound_cache.design_bounds(gp, gp, _filters(2.0), 1e-3, jobs=2)
    assert not any(cached for _, _, cached in forked.values())
    assert len(list((root / "bounds").glob("*.json"))) == 3
    monkeypatch.setenv("ETISO_CACHE_DIR", str(tmp_path / "other"))
    one = bound_cache.design_bounds(gp, gp, _filters(2.0), 1e-3, jobs=1)
    assert {k: v[0] for k, v in forked.items()} == {k: v[0] for k, v in one.items()}
    monkeypatch.setattr(riccati, "x_loop_h2", _failing_x_loop_h2)
    monkeypatch.setenv("ETISO_CACHE_DIR", str(tmp_path / "third"))
    failed = bound_cache.design_bounds(gp, gp, _filters(2.0), 1e-3, jobs=2)
    assert failed["x_loop"][:2] == (None, "no stabilising solution") and failed["full"][0] is not None
