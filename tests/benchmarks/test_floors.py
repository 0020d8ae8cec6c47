"""The realtime benchmarks' floors (benchmarks/floors.py): what they count, not how fast this machine is.

No figure here is a timing goal (those live in the benchmarks); these check that a late wake-up is one more
than a period after its deadline, that the ratios treat a clean floor sanely, and that both bare loops run
the number of periods asked for.
"""
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def floors():
    spec = importlib.util.spec_from_file_location("floors", ROOT / "benchmarks" / "floors.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("floors", module)
    spec.loader.exec_module(module)
    return module


def test_a_late_wake_up_is_more_than_one_period_after_its_deadline(floors):
    fs = 1000.0  # period 1 ms
    late = np.array([0.0, 0.5e-3, 1.0e-3, 1.001e-3, 5e-3])
    s = floors.lateness_summary(late, fs, "test")
    assert s["periods"] == 5
    assert s["late"] == 2  # exactly one period late is on time: the next sample is due then, not missed
    assert s["late_fraction"] == pytest.approx(0.4)
    assert s["max_ms"] == pytest.approx(5.0)
    assert s["p50_ms"] == pytest.approx(1.0)


def test_the_ratio_to_a_clean_floor(floors):
    assert floors.ratio(6, 3) == 2.0
    assert floors.ratio(0, 0) == 1.0  # both clean: the graph is at its floor
    assert floors.ratio(4, 0) == float("inf")  # misses where the machine had none
    assert floors.ratio(0, 5) == 0.0


@pytest.mark.parametrize("language", ["c", "python"])
def test_the_bare_loop_runs_every_period_it_is_asked_for(floors, language):
    fs, duration = 1000.0, 0.2
    s = floors.bare_loop(fs, duration, language)
    assert s["periods"] == 200
    assert 0 <= s["late"] <= s["periods"]
    assert s["p50_ms"] >= 0.0  # a deadline is never met early: the loops sleep to it (absolute)
    if language == "python":
        assert s["kind"] == "Python sleep+spin"
    assert s["kind"] in ("C clock_nanosleep", "Python sleep+spin")  # C, or Python where nothing compiles it
