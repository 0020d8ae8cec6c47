"""A disk cache of the colouring-filter fits, keyed by everything they are computed from.

The fits of a configuration take 17-24 s and are a pure function of the
configuration, the ground's files, the code and the numerical libraries.  Each
``etiso`` process used to refit them; now the first one stores them in
``$ETISO_CACHE_DIR`` (default ``$XDG_CACHE_HOME/et-isolation/fits``, else
``~/.cache/et-isolation/fits``) and the others read them back.  The key is a
SHA-256 of the configuration's values, the bytes of its ground file (an
``asd_file``) and of its measured noises (``sensors.noise_files``), every source and data file of the ``offline_opt`` package, and
the numpy and scipy versions: change any of them and the fits are made
again.  ``ETISO_NO_CACHE=1`` turns the cache off.  Entries are ``.npz``
files (read with ``allow_pickle=False``), written atomically; one that
cannot be read is ignored and replaced.  Two processes that need the same
missing entry fit it once: the first holds the entry's lock
(:func:`fitting`, an advisory ``flock`` released when its process ends,
however it ends), the other waits for it and then reads its entry.

Examples
--------
>>> from offline_opt.models.configuration import load_configuration
>>> len(cache_key(load_configuration("omnisens")))
64
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

PACKAGE = Path(__file__).resolve().parents[1]
FORMAT = 1  #: bump when the entry's layout changes


def cache_dir(part: str = "fits") -> Path | None:
    """Where the entries of ``part`` live ("fits"; "bounds": offline_opt.synthesis.bound_cache); None when
    ETISO_NO_CACHE is set.  With ETISO_CACHE_DIR the fits are in it, every other part in a folder of it."""
    if os.environ.get("ETISO_NO_CACHE"):
        return None
    given = os.environ.get("ETISO_CACHE_DIR")
    if given:
        return Path(given) if part == "fits" else Path(given) / part
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "et-isolation" / part


@functools.lru_cache(maxsize=1)
def _code_digest() -> str:
    """SHA-256 over the package's source and data files (names and bytes), in a stable order."""
    h = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
            h.update(str(path.relative_to(PACKAGE)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def cache_key(cfg) -> str:
    """The entry's name: a hash of all the fits depend on."""
    import scipy

    h = hashlib.sha256()
    values = dataclasses.asdict(cfg)
    values.pop("path", None)  # where the file is does not matter, what it says does
    h.update(json.dumps(values, sort_keys=True, default=repr).encode())
    asd_file = cfg.ground.asd_file
    if asd_file:
        path = Path(asd_file)
        if not path.is_absolute() and cfg.path:
            path = Path(cfg.path).parent / path
        h.update(path.read_bytes() if path.is_file() else b"missing")
    if cfg.sensors.noise_files is not None:  # the measured noises' bytes, like the ground's file
        from offline_opt.models.configuration import noise_file_paths

        base = Path(cfg.path).parent if cfg.path else Path(".")
        for name, path in sorted(noise_file_paths(cfg.sensors.noise_files, base).items()):
            h.update(name.encode() + (path.read_bytes() if path.is_file() else b"missing"))
    h.update(_code_digest().encode())
    h.update(f"numpy {np.__version__} scipy {scipy.__version__} format {FORMAT}".encode())
    return h.hexdigest()


def load(cfg) -> tuple | None:
    """The cached fits of ``cfg`` (the tuple genplant._fits returns), or None."""
    from .fitting import AsdFit

    where = cache_dir()
    if where is None:
        return None
    path = where / f"{cache_key(cfg)}.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            names = [str(n) for n in z["names"]]
            out = []
            for i, name in enumerate(names):
                out.append((name, AsdFit(name, z[f"{i}_zeros"], z[f"{i}_poles"], float(z[f"{i}_gain"]),
                                         tuple(float(v) for v in z[f"{i}_band_hz"]), z[f"{i}_f_hz"],
                                         z[f"{i}_target"], float(z[f"{i}_worst_db"]))))
            return tuple(out)
    except (OSError, KeyError, ValueError):  # absent, or unreadable: fit again (and replace it)
        return None


@contextlib.contextmanager
def fitting(cfg):
    """Hold ``cfg``'s entry's lock while its fits are made: another process that wants them waits, then loads.

    A no-op where the cache is off or its folder cannot be written (each process then fits on its own).

    >>> from offline_opt.models.configuration import load_configuration
    >>> with fitting(load_configuration("omnisens")):
    ...     pass
    """
    import fcntl

    where = cache_dir()
    handle = None
    if where is not None:
        try:
            where.mkdir(parents=True, exist_ok=True)
            handle = open(where / f"{cache_key(cfg)}.lock", "a")
            fcntl.flock(handle, fcntl.LOCK_EX)
        except OSError:
            if handle is not None:
                handle.close()
            handle = None
    try:
        yield
    finally:
        if handle is not None:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()


def store(cfg, fits: tuple) -> None:
    """Write the entry (atomically); a cache that cannot be written is not an error."""
    from offline_opt.atomic import write_bytes_atomic

    where = cache_dir()
    if where is None:
        return
    arrays = {"names": np.array([name for name, _fit in fits])}
    for i, (_name, fit) in enumerate(fits):
        arrays |= {f"{i}_zeros": fit.zeros, f"{i}_poles": fit.poles, f"{i}_gain": np.array(fit.gain),
                   f"{i}_band_hz": np.array(fit.band_hz), f"{i}_f_hz": fit.f_hz, f"{i}_target": fit.target,
                   f"{i}_worst_db": np.array(fit.worst_db)}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    try:
        where.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(where / f"{cache_key(cfg)}.npz", buf.getvalue(), overwrite=True)
    except OSError:
        pass
