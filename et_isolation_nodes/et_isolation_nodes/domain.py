"""A ROS_DOMAIN_ID of our own, so that runs on one machine never see each other.

Localhost-only discovery keeps a run off the network, not away from another
run on the same machine: two runs in one domain exchange messages on the same
topic names (a test once recorded another test's commands into its bag).  A
run therefore takes a domain id that no other process holds: an exclusive
``flock`` on ``<tmp>/etiso-ros-domains/<id>.lock``, held until it is
released or the process ends (the lock goes with the process, even on
SIGKILL).  Importable without ROS.

Examples
--------
>>> i = reserve_domain_id()
>>> 1 <= i <= 100
True
>>> release_domain_id(i)
"""
from __future__ import annotations

import fcntl
import os
import random
import tempfile
from pathlib import Path

LOCK_DIR = Path(tempfile.gettempdir()) / "etiso-ros-domains"
IDS = range(1, 101)  #: 0 is everyone's default; above ~101 the DDS ports can meet Linux's ephemeral range
_held: dict[int, int] = {}


def reserve_domain_id() -> int:
    """A domain id no other process holds, held by this one until :func:`release_domain_id`."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(IDS)
    random.SystemRandom().shuffle(ids)
    for i in ids:
        if i in _held:
            continue
        fd = os.open(LOCK_DIR / f"{i}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held[i] = fd
        return i
    raise RuntimeError(f"every ROS domain id {IDS.start}..{IDS.stop - 1} is held by another run on this machine "
                       f"(locks in {LOCK_DIR})")


def release_domain_id(i: int) -> None:
    fd = _held.pop(i, None)
    if fd is not None:
        os.close(fd)
