import functools
import contextlib
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# The fits' disk cache (offline_opt.plant.fit_cache) of this test session alone, inherited by every etiso
# process the tests start and by the workers of `pytest -n` (made once, by the controller): the first use of
# a configuration fits it for real, nothing comes from a developer's own cache.  ETISO_TEST_KEEP_CACHE=1 keeps
# the ETISO_CACHE_DIR given (make test-fast's own, in .pytest_cache: each entry is keyed by exactly what its
# fit reads, so none can be stale).
if not os.environ.get("ETISO_TEST_KEEP_CACHE") and not os.environ.get("PYTEST_XDIST_WORKER"):
    import tempfile

    os.environ["ETISO_CACHE_DIR"] = tempfile.mkdtemp(prefix="etiso-test-fits-")


#: The fits besides the first configuration's that a whole run needs, in about the order it needs them: a
#: process of their own makes them into the session's cache on the second core while the tests start on the
#: first one (offline_opt.plant.fit_cache: a fit that another process is making is read when it is done).
WARM_FITS = [("brs_t360", None), ("omnisens", "paper"), ("brs_t360", "paper")]
_warmer: list = []


def pytest_collection_finish(session):
    # Only a run of many tests in a fresh cache, in one process, gains from it: one module's run would wait on
    # fits it never uses, and the workers of `pytest -n 2` (make test-fast) already fill both cores, sharing
    # the fits that they both need.
    if (os.environ.get("ETISO_TEST_KEEP_CACHE") or os.environ.get("PYTEST_XDIST_WORKER") or len(session.items) < 100
            or _warmer):
        return
    import subprocess

    code = ("import sys; sys.path.insert(0, sys.argv[1]); from conftest import plant_for, WARM_FITS\n"
            "for name, kind in WARM_FITS: plant_for(name, kind)\n")
    _warmer.append(subprocess.Popen([sys.executable, "-c", code, str(Path(__file__).parent)],
                                    env=dict(os.environ, ETISO_TEST_KEEP_CACHE="1"),  # this session's cache
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))


def pytest_sessionfinish(session, exitstatus):
    for proc in _warmer:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def config_for(name: str, **synthesis):
    """A shipped configuration, its synthesis section changed by ``synthesis`` (e.g. design_plant="diagonal")."""
    import dataclasses

    from offline_opt.models.configuration import load_configuration

    cfg = load_configuration(name)
    return dataclasses.replace(cfg, synthesis=dataclasses.replace(cfg.synthesis, **synthesis)) if synthesis else cfg


PAPER = {"design_plant": "diagonal", "tilt_subtraction": False, "actuator_decoupling": False}
"""The paper's structure (Appendix C): the ISI's diagonal, no tilt subtraction, no actuator decoupling."""

PAPER_CONFIGS = ["omnisens", pytest.param("brs_t360", marks=pytest.mark.full)]
"""The configurations of a test on the paper's structure: brs_t360's case is the same code on another plant,
whose paper-structure fits (28 s of computing, W_theta's 25 s of it) nothing else in make test-fast needs, so
it runs in make test only (marked ``full``)."""


@functools.lru_cache(maxsize=None)
def plant_for(name: str, design_plant: str | None = None, **synthesis):
    """The generalized plant of a shipped configuration (its own design plant, or ``design_plant``; with
    ``design_plant="paper"`` the paper's whole structure, PAPER), its synthesis section changed by ``synthesis``."""
    from offline_opt.plant.genplant import build_generalized_plant

    if design_plant == "paper":
        synthesis = {**PAPER, **synthesis}
    elif design_plant:
        synthesis = {"design_plant": design_plant, **synthesis}
    return build_generalized_plant(config_for(name, **synthesis))


@pytest.fixture(scope="session", params=["omnisens", "brs_t360"])
def plant(request):
    """The shipped configurations' plants: the coupled ISI."""
    return plant_for(request.param)


@pytest.fixture(scope="session", params=PAPER_CONFIGS)
def paper_plant(request):
    """The paper's P (Appendix C): the ISI's diagonal, the displacement sensors' error a source of its own."""
    return plant_for(request.param, "paper")


@pytest.fixture(scope="session")
def etiso():
    """Path of the installed console script, falling back to python -m."""
    exe = Path(sys.executable).with_name("etiso")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "offline_opt.cli"]


@pytest.fixture(scope="session")
def forked_etiso():
    """``run(argv)``: etiso in a child forked from a process that has imported it once (tests/forked_etiso.py),
    for tests that start many short runs; the environment is the ``env`` fixture's."""
    from forked_etiso import ForkedEtiso

    server = ForkedEtiso(_with_root_on_path(), ROOT)
    yield server
    server.close()


@pytest.fixture(scope="session")
def obspy_data():
    import obspy

    return Path(obspy.__file__).parent / "signal" / "tests" / "data"


def _with_root_on_path() -> dict:
    """This process' environment with the checkout first on PYTHONPATH (what every etiso the tests start gets)."""
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    return e


@pytest.fixture()
def env():
    return _with_root_on_path()


@pytest.fixture(scope="session")
def nominal_filters(tmp_path_factory):
    """filters.json of each configuration's nominal (start 0) design at 1024 Hz: name -> path."""
    import json

    from offline_opt.export.nominal import nominal_filters_document

    d = tmp_path_factory.mktemp("filters")
    out = {}
    for name in ("omnisens", "brs_t360"):
        path = d / f"{name}.json"
        doc = nominal_filters_document(name, 1024.0)
        # The graph and analysis tests run these filters on the coupled ISI: the sampled loop must be stable
        # there (a growing mode, as the paper-structure nominal once had at 0.18 Hz, hides in short runs).
        assert doc["discrete"]["stable"] and doc["coupled_spectral_radius"] < 1.0, (name, doc["coupled_spectral_radius"])
        path.write_text(json.dumps(doc))
        out[name] = path
    return out


@pytest.fixture()
def ros_env(env):
    """A ROS environment of its own: localhost discovery and a domain id that no other run on this machine
    holds (et_isolation_nodes.domain: a test once recorded a concurrent run's commands into its bag)."""
    pytest.importorskip("rclpy", reason="the ros extra is not installed")
    from et_isolation_nodes.domain import release_domain_id, reserve_domain_id

    domain = reserve_domain_id()
    e = dict(env)
    e["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    e["ROS_DOMAIN_ID"] = str(domain)
    yield e
    release_domain_id(domain)


@contextlib.contextmanager
def dask_cluster(folder, worker_envs: list[dict]):
    """A Dask scheduler on localhost and, for each of ``worker_envs``, ``dask worker`` processes with that
    environment added (``{"nworkers": N}`` in it sets how many; one thread each); yields the address."""
    import json
    import subprocess
    import time

    # the workers import this checkout's offline_opt, as the tests do
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    bindir = os.path.dirname(sys.executable)
    log = open(folder / "cluster.log", "w")  # the scheduler's and workers' chatter (a pipe nobody reads would fill)
    sched = subprocess.Popen([os.path.join(bindir, "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                              "--no-dashboard", "--scheduler-file", str(folder / "s.json")],
                             env=env, stdout=log, stderr=subprocess.STDOUT)
    procs = [sched]
    try:
        deadline = time.monotonic() + 60
        while not (folder / "s.json").exists():
            assert time.monotonic() < deadline and sched.poll() is None, "the scheduler did not start"
            time.sleep(0.2)
        address = json.loads((folder / "s.json").read_text())["address"]
        total = 0
        for extra in worker_envs:
            extra = dict(extra)
            n = int(extra.pop("nworkers", 1))
            total += n
            procs.append(subprocess.Popen([os.path.join(bindir, "dask"), "worker", address, "--nworkers", str(n),
                                           "--nthreads", "1", "--no-dashboard", "--memory-limit", "0"],
                                          env={**env, **extra}, stdout=log, stderr=subprocess.STDOUT))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(total, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        log.close()


@pytest.fixture(scope="session")
def dask_scheduler(tmp_path_factory):
    """A Dask scheduler and two workers (one thread each), processes of their own on localhost; its address."""
    pytest.importorskip("distributed", reason="the cluster extra is not installed")
    with dask_cluster(tmp_path_factory.mktemp("dask"), [{"nworkers": 2}]) as address:
        yield address


def run_python(code: str, env: dict, timeout: float = 60.0) -> "subprocess.CompletedProcess":
    """``python -c code`` in ``env`` (a ROS test's own domain: ``ros_env``); it must exit 0 (its stderr in the
    message otherwise).  The tests that drive one node object by hand run it this way, in a process of its own."""
    import subprocess

    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, res.stderr[-3000:]
    return res
