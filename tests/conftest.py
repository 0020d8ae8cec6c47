import functools
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


@functools.lru_cache(maxsize=None)
def plant_for(name: str):
    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import build_generalized_plant

    return build_generalized_plant(load_configuration(name))


@pytest.fixture(scope="session", params=["omnisens", "brs_t360"])
def plant(request):
    return plant_for(request.param)


@pytest.fixture(scope="session")
def etiso():
    """Path of the installed console script, falling back to python -m."""
    exe = Path(sys.executable).with_name("etiso")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "offline_opt.cli"]


@pytest.fixture(scope="session")
def obspy_data():
    import obspy

    return Path(obspy.__file__).parent / "signal" / "tests" / "data"


@pytest.fixture()
def env():
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    return e


@pytest.fixture(scope="session")
def nominal_filters(tmp_path_factory):
    """filters.json of each configuration's nominal (start 0) design at 1024 Hz: name -> path."""
    import json

    from offline_opt.export.nominal import nominal_filters_document

    d = tmp_path_factory.mktemp("filters")
    out = {}
    for name in ("omnisens", "brs_t360"):
        path = d / f"{name}.json"
        path.write_text(json.dumps(nominal_filters_document(name, 1024.0)))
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
