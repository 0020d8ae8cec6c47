"""The fits' disk cache: the same fits back, a new key for any change, nothing trusted that cannot be read."""
import dataclasses

import numpy as np
import pytest

from offline_opt.models.configuration import load_configuration
from offline_opt.plant import fit_cache
from offline_opt.plant.genplant import _fit_all


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ETISO_CACHE_DIR", str(tmp_path / "fits"))
    monkeypatch.delenv("ETISO_NO_CACHE", raising=False)
    return tmp_path / "fits"


def _same(a, b):
    assert [n for n, _ in a] == [n for n, _ in b]
    for (_n, x), (_m, y) in zip(a, b):
        for field in ("zeros", "poles", "f_hz", "target"):
            assert np.array_equal(getattr(x, field), getattr(y, field)), (x.name, field)
        assert (x.gain, x.band_hz, x.worst_db, x.name) == (y.gain, y.band_hz, y.worst_db, y.name)


def test_what_is_stored_is_what_comes_back(cache):
    cfg = load_configuration("brs_t360")
    assert fit_cache.load(cfg) is None
    fits = _fit_all(cfg)
    fit_cache.store(cfg, fits)
    assert len(list(cache.glob("*.npz"))) == 1
    _same(fit_cache.load(cfg), fits)


def test_any_change_of_the_inputs_is_another_key(cache, tmp_path):
    cfg = load_configuration("omnisens")
    key = fit_cache.cache_key(cfg)
    assert fit_cache.cache_key(load_configuration("omnisens")) == key  # stable
    assert fit_cache.cache_key(dataclasses.replace(cfg, path="/elsewhere/omnisens.yaml")) == key  # where, not what
    hoqi = dataclasses.replace(cfg, hoqi=dataclasses.replace(cfg.hoqi, asd_m=(cfg.hoqi.asd_m[0] * 1.001, *cfg.hoqi.asd_m[1:])))
    assert fit_cache.cache_key(hoqi) != key
    fit = dataclasses.replace(cfg, fit=dataclasses.replace(cfg.fit, target_db=cfg.fit.target_db + 0.1))
    assert fit_cache.cache_key(fit) != key
    assert fit_cache.cache_key(load_configuration("brs_t360")) != key


def test_a_damaged_entry_is_ignored_and_the_cache_can_be_turned_off(cache, monkeypatch):
    cfg = load_configuration("brs_t360")
    cache.mkdir(parents=True)
    (cache / f"{fit_cache.cache_key(cfg)}.npz").write_bytes(b"not an npz file")
    assert fit_cache.load(cfg) is None
    monkeypatch.setenv("ETISO_NO_CACHE", "1")
    assert fit_cache.cache_dir() is None and fit_cache.load(cfg) is None
    fit_cache.store(cfg, ())  # nothing written, no error
    assert (cache / f"{fit_cache.cache_key(cfg)}.npz").read_bytes() == b"not an npz file"


def test_a_second_process_waits_for_the_fit_in_progress_and_reads_it(cache):
    """Two processes that need the same missing entry fit it once (the first's lock; the second reads)."""
    import os
    import subprocess
    import sys
    import time

    cfg = load_configuration("brs_t360")
    code = ("import sys\n"
            "import offline_opt.plant.genplant as g\n"
            "from offline_opt.models.configuration import load_configuration\n"
            "def refuse(cfg):\n"
            "    sys.exit('fitted again')\n"
            "g._fit_all = refuse\n"
            "cfg = load_configuration('brs_t360')\n"
            "print('waiting', flush=True)\n"
            "print(len(g._fits(cfg)), flush=True)\n")
    with fit_cache.fitting(cfg):  # this process is "fitting"
        proc = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "waiting"
        time.sleep(0.5)
        assert proc.poll() is None  # blocked on the lock, not fitting
        fit_cache.store(cfg, ())  # the fits made (an empty set stands in for them)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert out.strip() == "0"  # it read this process's entry
