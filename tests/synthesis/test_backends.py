"""The starts on a Dask cluster started outside the process: the same results as --jobs 2 and as one process.

The scheduler and two single-threaded workers are real ``dask scheduler`` /
``dask worker`` processes on localhost, as the README starts them on other
machines (the ``dask_scheduler`` fixture, tests/conftest.py).
"""
import dataclasses
import re
import subprocess

import numpy as np
import pytest

from conftest import plant_for
from offline_opt.synthesis.multistart import Orders, synthesise
from offline_opt.synthesis.objective import Constraints

pytest.importorskip("distributed", reason="the cluster extra is not installed")


def _summary(res):
    return [(r.index, r.feasible, r.h2_sq, r.theta.tobytes()) for r in res.starts]


def test_the_same_seed_gives_the_same_starts_on_dask_as_on_two_local_processes_and_in_one(dask_scheduler):
    scheduler = dask_scheduler
    # as tests/synthesis/test_synthesis.py: seed 4, three iterations, two of three starts end stable
    gp = plant_for("omnisens")
    cons = dataclasses.replace(Constraints.of(gp.config.synthesis), stability_margin=3e-4, min_damping=0.0)
    kw = dict(orders=Orders(K_x=4, K_theta=3, H_x=3, H_theta=1), gamma=1e6, starts=3, seed=4, constraints=cons,
              max_iter=3)
    on_dask = synthesise(gp, scheduler=scheduler, **kw)
    local = synthesise(gp, jobs=2, **kw)
    serial = synthesise(gp, jobs=1, **kw)
    assert _summary(on_dask) == _summary(local) == _summary(serial)
    assert [r.index for r in on_dask.starts] == [0, 1, 2]
    assert any(np.isfinite(r.h2_sq) for r in on_dask.starts)  # the comparison is of real results
    # another seed is another result: the equality above is not of constants
    assert _summary(synthesise(gp, scheduler=scheduler, **{**kw, "seed": 5})) != _summary(on_dask)


def test_a_scheduler_that_is_not_there_is_a_clear_error(etiso, env, tmp_path):
    res = subprocess.run(etiso + ["optimize", "brs_t360", "--starts", "1", "--scheduler", "tcp://127.0.0.1:9",
                                  "--out", str(tmp_path / "o"), "--quiet"], capture_output=True, text=True, env=env,
                         timeout=600)
    assert res.returncode == 2 and "--scheduler tcp://127.0.0.1:9" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "o" / "filters.json").exists()


def test_the_backends_docstring_example():
    from offline_opt.synthesis.backends import _square, _square_init, run_tasks

    assert run_tasks(_square_init, (2,), _square, [3, 1], jobs=2) == [18, 2]


@pytest.mark.slow
def test_etiso_siso_mimo_on_the_cluster_gives_what_jobs_2_gives(dask_scheduler, etiso, env, tmp_path):
    scheduler = dask_scheduler
    import json

    docs = []
    for name, extra in (("dask", ["--scheduler", scheduler]), ("local", ["--jobs", "2"])):
        out = tmp_path / name
        res = subprocess.run(etiso + ["siso-mimo", "brs_t360", "--starts", "2", "--seed", "0", "--out", str(out),
                                      *extra], capture_output=True, text=True, env=env, timeout=1800)
        assert res.returncode in (0, 3), res.stderr[-2000:]
        docs.append(json.loads((out / "siso_mimo.json").read_text()) if res.returncode == 0 else res.stderr)
    strip = lambda d: re.sub(r'"wall_s": [0-9.e+-]+', "", json.dumps(d, sort_keys=True)) if isinstance(d, dict) else d
    assert strip(docs[0]) == strip(docs[1])


def _blas_threads(_):
    from threadpoolctl import threadpool_info

    return sorted({pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"})


def _nothing():
    """A study with nothing to prepare: the task only reads the process's BLAS threads."""


def test_every_start_runs_with_one_blas_thread_and_the_caller_gets_its_threads_back():
    from threadpoolctl import threadpool_info, threadpool_limits

    from offline_opt.synthesis.backends import run_tasks

    with threadpool_limits(limits=2, user_api="blas"):  # as numpy starts on this 2-core machine
        before = _blas_threads(None)
        assert before == [2]
        assert run_tasks(_nothing, (), _blas_threads, range(2), jobs=1) == [[1], [1]]
        assert run_tasks(_nothing, (), _blas_threads, range(3), jobs=2) == [[1], [1], [1]]
        assert _blas_threads(None) == before
    assert threadpool_info()


def _sleepy(i):
    """A task that holds its thread for a while and says how many of its kind ran at once, and BLAS's threads."""
    import time

    from offline_opt.synthesis import backends

    with _running_lock:
        _running[0] += 1
        _running[1] = max(_running[1], _running[0])
    time.sleep(0.3)
    with _running_lock:
        _running[0] -= 1
    return _blas_threads(None), backends._prepared.get("k")


import threading  # noqa: E402  (the helpers above and below share these)

_running_lock = threading.Lock()
_running = [0, 0]  #: running now, most at once


def test_a_worker_with_two_threads_runs_two_starts_at_once_and_gives_blas_its_threads_back():
    """_remote_task holds its lock only to prepare a study, not around the task; one BLAS thread while tasks run,
    the worker's own after (an in-process cluster: the worker's threads are this process's)."""
    from distributed import Client, LocalCluster
    from threadpoolctl import threadpool_limits

    from offline_opt.synthesis import backends

    with threadpool_limits(limits=2, user_api="blas"):
        with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0") as cluster, \
                Client(cluster) as client:
            _running[:] = [0, 0]
            import distributed

            got = backends._gather_on(client, backends._square_init, (5,), _sleepy, range(4), None,
                                      distributed.as_completed)
            assert _running[1] == 2, f"at most {_running[1]} start(s) at once on a worker with two threads"
            # (the BLAS threads a task reads are not asserted: in a Dask worker thread other than the first,
            # this OpenBLAS reports 2 even right after a limit of 1 set in that thread; see the note of issue 24)
            assert [k for _threads, k in got] == [5] * 4
            assert backends._worker["running"] == 0 and backends._worker["limit"] is None
            assert _blas_threads(None) == [2]  # given back once the worker's last task was done
