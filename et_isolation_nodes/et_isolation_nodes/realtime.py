"""realtime: what a node process can ask of the OS and of Python to keep its deadlines.

* :func:`request_scheduling`: SCHED_FIFO at a priority and a CPU affinity
  (``os.sched_setscheduler``, ``os.sched_setaffinity``), as ros2_control asks
  for its update loop.  Where the system refuses (no CAP_SYS_NICE, an
  RLIMIT_RTPRIO of 0, a container without RT budget), it says so once and
  the run goes on under the policy it had.
* :class:`QuietGC`: Python's cyclic garbage collector out of the hot path.
  Everything built at configure time is frozen (``gc.freeze``: a collection
  no longer walks it) and automatic collection is off while the graph runs;
  :meth:`QuietGC.collect` collects the young generations, from a timer, at a
  point between callbacks, and the oldest every 10 s (what was promoted
  since).  The 10-70 ms pauses seen before were full collections over the
  models' objects, which are frozen now.

Examples
--------
>>> got = request_scheduling(None)
>>> got["policy"] in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")
True
"""
from __future__ import annotations

import gc
import os
import sys
import time

#: the environment variables through which the launcher hands --rt-priority and --cpus to every node process
PRIORITY_ENV, CPUS_ENV = "ETISO_RT_PRIORITY", "ETISO_CPUS"

_POLICIES = {getattr(os, n): n for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")
             if hasattr(os, n)}


def parse_cpus(text: str) -> set[int]:
    """"0,2-3" -> {0, 2, 3}; a clear error for anything else."""
    cpus: set[int] = set()
    try:
        for part in filter(None, (p.strip() for p in text.split(","))):
            lo, _, hi = part.partition("-")
            cpus.update(range(int(lo), int(hi or lo) + 1))
    except ValueError:
        raise ValueError(f"--cpus: expected CPU numbers such as 1 or 0,2-3, got {text!r}") from None
    if not cpus:
        raise ValueError(f"--cpus: no CPU in {text!r}")
    return cpus


def request_scheduling(priority: int | None, cpus: set[int] | None = None, say=None) -> dict:
    """Ask for SCHED_FIFO at ``priority`` (1-99) and the CPU set ``cpus``; report what this process got.

    Returns ``{"policy", "priority", "cpus", "refused"}``; ``refused`` is the
    reason the system gave, or None.  ``say`` (default: a line on stderr)
    is called once with that reason.
    """
    say = say or (lambda line: print(line, file=sys.stderr, flush=True))
    refused = []
    global _before
    if _before is None:
        _before = (os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0))
    if priority is not None:
        if not 1 <= int(priority) <= 99:
            raise ValueError(f"--rt-priority: expected 1 to 99 (SCHED_FIFO's range), got {priority}")
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        except OSError as exc:
            refused.append(f"SCHED_FIFO priority {priority} refused ({exc.strerror or exc}); running under the "
                           f"default policy")
    if cpus:
        try:
            os.sched_setaffinity(0, cpus)
        except OSError as exc:
            refused.append(f"CPU affinity {sorted(cpus)} refused ({exc.strerror or exc})")
    if refused:
        say("realtime: " + "; ".join(refused))
    policy = os.sched_getscheduler(0)
    return {"policy": _POLICIES.get(policy, str(policy)), "priority": os.sched_getparam(0).sched_priority,
            "cpus": sorted(os.sched_getaffinity(0)), "refused": "; ".join(refused) or None}


_before = None  #: this process's scheduling before the first request_scheduling


def restore_scheduling() -> None:
    """Back to the policy, priority and CPUs this process had before :func:`request_scheduling` (a run inside a
    longer-lived process, a benchmark's or a test's, leaves no SCHED_FIFO behind)."""
    global _before
    if _before is None:
        return
    policy, param, cpus = _before
    _before = None
    # Each on its own: a refused policy must not leave the affinity behind (nor the other way round).
    try:
        os.sched_setscheduler(0, policy, param)
    except OSError:  # lowering one's own policy is allowed; a container's seccomp may still refuse the call
        pass
    try:
        os.sched_setaffinity(0, cpus)
    except OSError:  # CPUs taken away since (a cgroup's cpuset changed): what is left is all there is
        pass


def wait_until(due: float) -> float:
    """Return at ``time.perf_counter()`` >= ``due``, the time then: asleep until 0.1 ms before, spinning after
    (a sleep alone wakes up to a scheduler tick late)."""
    while True:
        now = time.perf_counter()
        if now >= due:
            return now
        if due - now > 2e-4:
            time.sleep(due - now - 1e-4)


def scheduling_from_env(say=None) -> dict | None:
    """request_scheduling with the launcher's environment variables, if it set them (else None)."""
    priority, cpus = os.environ.get(PRIORITY_ENV), os.environ.get(CPUS_ENV)
    if not priority and not cpus:
        return None
    return request_scheduling(int(priority) if priority else None, parse_cpus(cpus) if cpus else None, say)


class QuietGC:
    """Freeze what exists, stop automatic collection, collect when told; undone on exit.

    :meth:`collect` is called from a timer, between callbacks (between the grants of a realtime run).  It
    collects the young generations, and every ``full_every_s`` the oldest one too: what survives two young
    collections is promoted there, and with automatic collection off a cycle promoted there would never be
    freed (an hour's run would grow).  The frozen objects are not walked, so a full collection here costs
    what was promoted since the last one; its pause is measured and reported apart.

    >>> with QuietGC(full_every_s=0.0) as quiet:
    ...     quiet.collect()
    >>> quiet.collections, quiet.full_collections
    (1, 1)
    """

    def __init__(self, full_every_s: float = 10.0):
        self.full_every_s = float(full_every_s)
        self.collections = 0
        self.max_pause_s = 0.0
        self.full_collections = 0
        self.max_full_pause_s = 0.0
        self._last_full = None
        self._was_enabled = gc.isenabled()

    def __enter__(self) -> "QuietGC":
        gc.collect()
        gc.freeze()
        gc.disable()
        self._last_full = time.perf_counter()
        return self

    def collect(self) -> None:
        t0 = time.perf_counter()
        full = self._last_full is None or t0 - self._last_full >= self.full_every_s
        gc.collect(2 if full else 1)
        pause = time.perf_counter() - t0
        self.collections += 1
        if full:
            self._last_full = t0
            self.full_collections += 1
            self.max_full_pause_s = max(self.max_full_pause_s, pause)
        else:
            self.max_pause_s = max(self.max_pause_s, pause)

    def __exit__(self, *exc) -> None:
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()

    def report(self) -> dict:
        """Collections made, the longest young-generation pause and the longest full one (ms)."""
        return {"collections": self.collections, "max_pause_ms": self.max_pause_s * 1e3,
                "full_collections": self.full_collections, "max_full_pause_ms": self.max_full_pause_s * 1e3}
