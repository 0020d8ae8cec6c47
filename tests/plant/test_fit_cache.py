"""The fits' disk cache: the same fit back, a new key for any change of what a fit reads and for nothing else,
nothing trusted that cannot be read, and processes that need the same fits making each of them once."""
import dataclasses
import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from conftest import PAPER, config_for
from offline_opt.models.configuration import load_configuration
from offline_opt.plant import fit_cache
from offline_opt.plant.fit_cache import FitSpec, TabulatedAsd
from offline_opt.plant.genplant import fit_specs

#: two cheap fits (a first and a second order low-pass, each fitted in well under a second)
SPECS = textwrap.dedent("""
    import numpy as np
    from offline_opt.plant.fit_cache import FitSpec
    LOW = FitSpec("low", lambda f: 1.0 / np.abs(1 + 1j * f / 0.3), dict(band_hz=(1e-2, 1e2), max_order=2))
    SECOND = FitSpec("second", lambda f: 1.0 / np.abs(1 + 1j * f / 3.0) ** 2, dict(band_hz=(1e-2, 1e2), max_order=3))
""")
namespace: dict = {}
exec(SPECS, namespace)
LOW, SECOND = namespace["LOW"], namespace["SECOND"]


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ETISO_CACHE_DIR", str(tmp_path / "fits"))
    monkeypatch.delenv("ETISO_NO_CACHE", raising=False)
    return tmp_path / "fits"


def _same(x, y):
    for field in ("zeros", "poles", "f_hz", "target"):
        assert np.array_equal(getattr(x, field), getattr(y, field)), (x.name, field)
    assert (x.gain, x.band_hz, x.worst_db, x.name) == (y.gain, y.band_hz, y.worst_db, y.name)


def _refuse_to_fit(monkeypatch):
    def refuse(spec):
        raise AssertionError(f"{spec.name} fitted again")

    monkeypatch.setattr(FitSpec, "make", refuse)


def test_what_is_stored_is_what_comes_back(cache, monkeypatch):
    from offline_opt.plant.fitting import fit_asd

    fits = fit_cache.fit_all([LOW, SECOND])
    assert list(fits) == ["low", "second"] and len(list(cache.glob("*.npz"))) == 2
    _same(fits["low"], fit_asd("low", LOW.asd, **LOW.params))  # the table gives the fit of the function itself
    _refuse_to_fit(monkeypatch)
    again = fit_cache.fit_all([SECOND, LOW])
    assert list(again) == ["second", "low"]
    for name in fits:
        _same(again[name], fits[name])


def test_a_key_changes_with_what_a_fit_reads_and_with_nothing_else():
    cfg = load_configuration("omnisens")
    keys = {s.name: s.key() for s in fit_specs(cfg)}
    assert {s.name: s.key() for s in fit_specs(load_configuration("omnisens"))} == keys  # stable
    moved = dataclasses.replace(cfg, path="/elsewhere/omnisens.yaml")
    assert {s.name: s.key() for s in fit_specs(moved)} == keys  # where the file is, not what it says
    # the HoQI's noise: its own fit and those that read it (xi sees every source), never the ground's fits
    hoqi = dataclasses.replace(cfg, hoqi=dataclasses.replace(cfg.hoqi, asd_m=(cfg.hoqi.asd_m[0] * 1.001,
                                                                             *cfg.hoqi.asd_m[1:])))
    changed = {s.name for s in fit_specs(hoqi) if s.key() != keys[s.name]}
    assert {"hoqi", "W_x"} <= changed and not changed & {"g_x", "g_theta"}
    fit = dataclasses.replace(cfg, fit=dataclasses.replace(cfg.fit, target_db=cfg.fit.target_db + 0.1))
    assert all(s.key() != keys[s.name] for s in fit_specs(fit))
    # the paper's structure shares the fits whose values agree with the coupled ISI's, and has its own weights
    paper = {s.name: s.key() for s in fit_specs(config_for("omnisens", **PAPER))}
    assert {n for n in keys if paper[n] == keys[n]} == {"g_x", "g_theta", "eta_theta_sens", "eta_x_sens", "hoqi"}
    assert LOW.key() != dataclasses.replace(LOW, name="other").key()
    assert LOW.key() != dataclasses.replace(LOW, params=dict(LOW.params, max_order=3)).key()


def test_a_key_changes_with_the_blas_kernels_and_the_fits_do_too():
    """OpenBLAS picks its kernels by CPU (OPENBLAS_CORETYPE overrides them, as another x86 machine would), and
    the same fit comes out bit-different under each: an entry made under one must not serve another."""
    code = SPECS + textwrap.dedent("""
        import hashlib, sys
        from offline_opt.models.configuration import load_configuration
        from offline_opt.plant.genplant import fit_specs
        spec = next(s for s in fit_specs(load_configuration("brs_t360")) if s.name == "eta_theta_sens")
        fit = spec.make()
        print(LOW.key(), hashlib.sha256(fit.poles.tobytes()).hexdigest())
    """)
    out = {}
    for kernel in ("Haswell", "Sandybridge"):
        env = dict(os.environ, OPENBLAS_CORETYPE=kernel, ETISO_NO_CACHE="1",
                   PYTHONPATH=str(fit_cache.PACKAGE.parent) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        out[kernel] = res.stdout.split()
    assert out["Haswell"][0] != out["Sandybridge"][0]  # the keys
    assert out["Haswell"][1] != out["Sandybridge"][1]  # the fits themselves (which is why)


def test_the_fit_reads_only_the_hashed_values():
    grid = LOW.grids[0]
    table = TabulatedAsd(LOW.grids, LOW.values)
    assert np.array_equal(table(grid.copy()), LOW.values[0])
    with pytest.raises(RuntimeError, match="evaluation_grids"):
        table(grid[:-1])
    with pytest.raises(RuntimeError, match="evaluation_grids"):
        table(grid * (1 + 1e-15))


def test_the_code_digest_covers_what_the_fit_imports_and_nothing_else(tmp_path, monkeypatch):
    """On a package of four modules: the digest of `a` follows a (its own edit), b (imported inside a
    function), c (imported by b through its package) and not d (imported by no one of them)."""
    package = tmp_path / "offline_opt"
    (package / "sub").mkdir(parents=True)
    for name, text in {"__init__.py": "", "sub/__init__.py": "", "a.py": "def f():\n    from .sub import b\n",
                       "sub/b.py": "from offline_opt.sub import c\n", "sub/c.py": "X = 1\n", "d.py": "Y = 1\n"}.items():
        (package / name).write_text(text)
    monkeypatch.setattr(fit_cache, "PACKAGE", package)

    def digest():
        fit_cache.code_digest.cache_clear()
        return fit_cache.code_digest("offline_opt.a")

    assert fit_cache.module_closure("offline_opt.a") == ["offline_opt", "offline_opt.a", "offline_opt.sub",
                                                         "offline_opt.sub.b", "offline_opt.sub.c"]
    before = digest()
    (package / "d.py").write_text("Y = 2\n")
    assert digest() == before
    for edited in ("sub/c.py", "sub/b.py", "a.py"):
        (package / edited).write_text((package / edited).read_text() + "# edited\n")
        after = digest()
        assert after != before, edited
        before = after
    fit_cache.code_digest.cache_clear()


def test_the_real_fits_code_closure():
    closure = fit_cache.module_closure(*fit_cache.FIT_MODULES)
    assert {"offline_opt.plant.fitting", "offline_opt.plant.fit_cache", "offline_opt.statespace"} <= set(closure)
    assert not [m for m in closure if m.startswith(("offline_opt.synthesis", "offline_opt.models"))]


def test_a_damaged_entry_is_ignored_and_replaced_and_the_cache_can_be_turned_off(cache, monkeypatch):
    cache.mkdir(parents=True)
    entry = cache / f"{LOW.key()}.npz"
    entry.write_bytes(b"not an npz file")
    assert fit_cache.load(LOW.key()) is None
    fit = fit_cache.fit_all([LOW])["low"]
    _same(fit_cache.load(LOW.key()), fit)  # replaced
    entry.write_bytes(b"not an npz file")
    monkeypatch.setenv("ETISO_NO_CACHE", "1")
    assert fit_cache.cache_dir() is None and fit_cache.load(LOW.key()) is None
    assert fit_cache.missing([LOW]) == ["low"]
    fit_cache.fit_all([LOW])  # fitted, nothing written, no error
    assert entry.read_bytes() == b"not an npz file"


def test_a_process_skips_the_fit_in_progress_makes_the_next_and_then_reads_the_first(cache):
    """This process holds LOW's lock, as if fitting it: another one that needs LOW and SECOND makes SECOND,
    waits for LOW, and reads the LOW that this process stores (it never fits LOW itself)."""
    code = SPECS + textwrap.dedent("""
        from offline_opt.plant import fit_cache
        made = []
        make = FitSpec.make
        FitSpec.make = lambda spec: made.append(spec.name) or make(spec)
        fits = fit_cache.fit_all([LOW, SECOND])
        print("made", made, fits["low"].order, flush=True)
    """)
    with fit_cache.entry_lock(LOW.key()):
        proc = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 120
        while fit_cache.load(SECOND.key()) is None and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert fit_cache.load(SECOND.key()) is not None and proc.poll() is None  # waiting for LOW, not fitting it
        stand_in = dataclasses.replace(fit_cache.load(SECOND.key()), name="low")  # an order-2 stand-in
        fit_cache.store(LOW.key(), stand_in)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert out.split() == ["made", "['second']", "2"]
