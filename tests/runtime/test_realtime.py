"""et_isolation_nodes.realtime without ROS: what restore_scheduling puts back, and the garbage collector's
collections between grants."""
import gc
import os

from et_isolation_nodes import realtime


def test_a_refused_policy_still_restores_the_affinity(monkeypatch):
    """restore_scheduling sets policy and affinity each on its own: a refused sched_setscheduler (a seccomp
    profile) must not leave the run's CPU affinity behind."""
    calls = []
    before = (os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0))
    monkeypatch.setattr(realtime, "_before", before)

    def refused(*args):
        calls.append("policy")
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(realtime.os, "sched_setscheduler", refused)
    monkeypatch.setattr(realtime.os, "sched_setaffinity", lambda pid, cpus: calls.append(("affinity", set(cpus))))
    realtime.restore_scheduling()
    assert calls == ["policy", ("affinity", set(before[2]))]
    assert realtime._before is None


def test_a_cycle_promoted_to_the_oldest_generation_is_freed_by_the_periodic_full_collection():
    """With automatic collection off, a reference cycle that survived two young collections sits in generation 2;
    QuietGC's young collections alone never free it, its full one (every full_every_s) does."""
    import weakref

    class Node:
        """A plain object that can sit in a reference cycle (and be weakly referenced)."""

    with realtime.QuietGC(full_every_s=3600.0) as quiet:
        a, b = Node(), Node()
        a.other, b.other = b, a
        alive = weakref.ref(a)
        gc.collect(0)
        gc.collect(1)  # promoted to generation 2 while still referenced
        del a, b
        for _ in range(3):
            quiet.collect()
        assert alive() is not None and quiet.full_collections == 0  # young collections do not reach it
        quiet.full_every_s = 0.0
        quiet.collect()
        assert alive() is None and quiet.full_collections == 1
        report = quiet.report()
        assert report["full_collections"] == 1 and report["collections"] == 4 and report["max_full_pause_ms"] > 0.0
