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
