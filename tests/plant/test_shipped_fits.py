"""The shipped configurations' colouring fits are data (offline_opt/configs/fits/, scripts/ship_fits.py).

A fit is bit-different under each BLAS kernel, and where it extrapolates below its band two kernels' fits
were many times apart (BRS-T360's W_x 7x at 1 mHz), so one design scored 19.9 on one machine's P and 17.9
on another's.  Shipped, every machine builds P from the same zeros and poles.
"""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from offline_opt.models.configuration import NAMED, load_configuration
from offline_opt.plant import fit_cache
from offline_opt.plant.fit_cache import FitSpec
from offline_opt.plant.genplant import fit_specs

LOW = FitSpec("low", lambda f: 1.0 / np.abs(1 + 1j * f / 0.3), dict(band_hz=(1e-2, 1e2), max_order=2))


@pytest.mark.parametrize("name", NAMED)
def test_every_fit_of_a_shipped_configuration_is_shipped(name, monkeypatch):
    monkeypatch.delenv("ETISO_NO_SHIPPED_FITS", raising=False)
    absent = [s.name for s in fit_specs(load_configuration(name)) if fit_cache.load_shipped(s) is None]
    assert not absent, (f"{name}: {absent} not shipped in {fit_cache.SHIPPED_DIR} (a model changed its values?): "
                        f"run scripts/ship_fits.py")


def test_the_shipped_fits_serve_without_a_cache_and_without_fitting(monkeypatch):
    monkeypatch.setenv("ETISO_NO_CACHE", "1")
    monkeypatch.delenv("ETISO_NO_SHIPPED_FITS", raising=False)

    def refuse(spec):
        raise AssertionError(f"{spec.name} fitted")

    monkeypatch.setattr(FitSpec, "make", refuse)
    specs = fit_specs(load_configuration("brs_t360"))
    fits = fit_cache.fit_all(specs)
    assert list(fits) == [s.name for s in specs]
    for spec in specs:
        with np.load(fit_cache.SHIPPED_DIR / f"{spec.input_key()}.npz") as z:
            assert np.array_equal(fits[spec.name].zeros, z["zeros"]) and np.array_equal(fits[spec.name].poles, z["poles"])
    assert fit_cache.missing(specs) == []


def test_a_shipped_fit_is_used_only_when_it_is_sound(tmp_path, monkeypatch):
    """Damaged, of another name, off its recorded error (the gain doubled: 6 dB), without its values or with
    values 1e-7 away from the model's is not used; ETISO_NO_SHIPPED_FITS turns the shipped fits off."""
    monkeypatch.setattr(fit_cache, "SHIPPED_DIR", tmp_path)
    monkeypatch.delenv("ETISO_NO_SHIPPED_FITS", raising=False)
    fit = LOW.make()
    entry = tmp_path / f"{LOW.input_key()}.npz"
    assert fit_cache.load_shipped(LOW) is None  # none shipped
    entry.write_bytes(fit_cache.entry_bytes(fit, LOW))
    got = fit_cache.load_shipped(LOW)
    assert got is not None and np.array_equal(got.poles, fit.poles) and got.gain == fit.gain
    entry.write_bytes(fit_cache.entry_bytes(dataclasses.replace(fit, gain=2 * fit.gain), LOW))
    assert fit_cache.load_shipped(LOW) is None
    entry.write_bytes(fit_cache.entry_bytes(dataclasses.replace(fit, name="other"), LOW))
    assert fit_cache.load_shipped(LOW) is None
    entry.write_bytes(b"not an npz file")
    assert fit_cache.load_shipped(LOW) is None
    entry.write_bytes(fit_cache.entry_bytes(fit))  # the cache's layout: no values to hold the model to
    assert fit_cache.load_shipped(LOW) is None
    nudged = FitSpec("low", lambda f: LOW.asd(f) * (1 + 1e-7), LOW.params)  # the same key, other values
    assert nudged.input_key() == LOW.input_key()
    entry.write_bytes(fit_cache.entry_bytes(fit, nudged))
    assert fit_cache.load_shipped(LOW) is None
    entry.write_bytes(fit_cache.entry_bytes(fit, LOW))
    monkeypatch.setenv("ETISO_NO_SHIPPED_FITS", "1")
    assert fit_cache.load_shipped(LOW) is None


def test_the_input_key_ignores_the_code_and_the_libraries(monkeypatch):
    before_input, before_key = LOW.input_key(), LOW.key()
    monkeypatch.setattr(fit_cache, "code_digest", lambda *m: "another code")
    monkeypatch.setattr(fit_cache, "blas_kernels", lambda: "another library")
    assert LOW.input_key() == before_input and LOW.key() != before_key
    moved = FitSpec("low", LOW.asd, dict(LOW.params, max_order=3))
    assert moved.input_key() != before_input  # what the fit is of


def test_another_kernel_builds_the_same_plant():
    """Under OPENBLAS_CORETYPE=Sandybridge and Haswell, with no cache, BRS-T360's fits (the W_x that differed
    7x at 1 mHz when each kernel fitted its own) are the same bits."""
    code = ("import hashlib, numpy as np\n"
            "from offline_opt.models.configuration import load_configuration\n"
            "from offline_opt.plant.genplant import fit_colouring_filters\n"
            "fits = fit_colouring_filters(load_configuration('brs_t360'))\n"
            "h = hashlib.sha256()\n"
            "for name in sorted(fits):\n"
            "    h.update(fits[name].zeros.tobytes() + fits[name].poles.tobytes() + np.float64(fits[name].gain).tobytes())\n"
            "print(h.hexdigest())\n")
    out = set()
    for kernel in ("Haswell", "Sandybridge"):
        env = dict(os.environ, OPENBLAS_CORETYPE=kernel, ETISO_NO_CACHE="1",
                   PYTHONPATH=str(fit_cache.PACKAGE.parent) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        env.pop("ETISO_NO_SHIPPED_FITS", None)
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        out.add(res.stdout.strip())
    assert len(out) == 1
