"""A disk cache of the colouring-filter fits: one entry a fit, keyed by exactly what that fit reads.

A fit (:func:`offline_opt.plant.fitting.fit_asd`) reads its ASD at the points of
:func:`~offline_opt.plant.fitting.evaluation_grids` and nowhere else.  Its result is then fixed by its
keyword arguments, the code it runs and the numerical libraries.  The key is a SHA-256 of:

- the fit's name and keyword arguments;
- the ASD's values at those points (the exact bytes);
- the source of ``fitting.py`` and of every module of ours that it imports, directly or not, found from
  the import statements (:func:`code_digest`), and of this module;
- the numpy and scipy versions, and the BLAS and LAPACK libraries that they run on with the kernels that
  those chose (:func:`blas_kernels`: OpenBLAS picks its kernels by CPU, ``OPENBLAS_CORETYPE`` overrides
  them, and the fits' least squares come out bit-different under each).

The fit itself runs on a table of the hashed values (:class:`TabulatedAsd`), which refuses any other
point, so the key cannot miss an input.  What follows from that:

- two configurations share every fit whose values agree: the paper's structure and the coupled ISI share
  their ground, sensor and readout fits;
- an edit of the models changes the key of the fits whose values it changes, and of no other;
- an edit of code that the fits do not run (the synthesis, the nodes) keeps every entry.

Where the entries live: ``$ETISO_CACHE_DIR`` (default ``$XDG_CACHE_HOME/et-isolation/fits``, else
``~/.cache/et-isolation/fits``).  ``ETISO_NO_CACHE=1`` turns the cache off.  Entries are ``.npz`` files,
read with ``allow_pickle=False`` and written atomically; one that cannot be read is ignored and replaced.

**Shipped fits come first.** The same fit is bit-different under each BLAS kernel, and outside its band,
where it is only an extrapolation, two kernels' fits can differ many times over (BRS-T360's W_x 7x at 1 mHz;
its cost lies half there, so the same design scored 19.9 on one kernel's fits and 17.9 on another's).  The
shipped configurations' fits are therefore data: ``offline_opt/configs/fits/<input key>.npz``, written by
``scripts/ship_fits.py``.  Their key (:meth:`FitSpec.input_key`) is what the fit is *of*: its name, its
arguments and its ASD's values (rounded: the models' values differ in their last bits between kernels
too), not the code or the arithmetic that made it.  So every machine builds P from the same zeros and
poles.  A shipped entry holds the values it was made from; it is used only if they agree with the model's
to 1e-9 and its response meets its recorded error on them.  ``ETISO_NO_SHIPPED_FITS=1`` ignores the
shipped fits (the script sets it to make missing ones).

Processes that need the same fits share the work (:func:`fit_all`).  Each fit is made under its entry's
lock (an advisory ``flock``, released when its process ends, however it ends).  A process skips a fit
that another one is making, makes the next free one, and reads the skipped one when it is done.

Examples
--------
>>> import numpy as np
>>> spec = FitSpec("demo", lambda f: 1.0 / np.abs(1 + 1j * f / 0.3), dict(band_hz=(1e-2, 1e2), max_order=2))
>>> len(spec.key())
64
"""
from __future__ import annotations

import ast
import contextlib
import dataclasses
import functools
import hashlib
import io
import json
import os
from pathlib import Path
from typing import Callable

import numpy as np

PACKAGE = Path(__file__).resolve().parents[1]
FORMAT = 2  #: bump when the entry's layout changes
FIT_MODULES = ("offline_opt.plant.fitting", "offline_opt.plant.fit_cache")  #: the code that a fit runs
SHIPPED_DIR = PACKAGE / "configs" / "fits"  #: the shipped configurations' fits (scripts/ship_fits.py)
SHIPPED_TOLERANCE_DB = 0.05  #: a shipped fit's error on its values may exceed its recorded one by this much
SHIPPED_RTOL = 1e-9  #: and its values, stored with it, may differ from the model's by this much (rounding)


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


def _module_path(module: str) -> Path | None:
    """The source file of one of our modules (``offline_opt.x.y``), or None for anything else."""
    parts = module.split(".")
    if parts[0] != PACKAGE.name:
        return None
    base = PACKAGE.parent.joinpath(*parts)
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _imported(module: str, path: Path) -> set[str]:
    """Every module that ``module`` names in an import statement, anywhere in it (lazy imports included)."""
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                head = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(head + ([node.module] if node.module else []))
            names.add(base)
            names |= {f"{base}.{a.name}" for a in node.names}  # `from pkg import module`
    # a module's parents run first (their __init__)
    return {".".join(n.split(".")[:i]) for n in names for i in range(1, n.count(".") + 2)}


def module_closure(*modules: str) -> list[str]:
    """``modules`` and every module of ours that they import, directly or not, sorted.

    >>> "offline_opt.statespace" in module_closure("offline_opt.plant.fitting")
    True
    >>> "offline_opt.synthesis.objective" in module_closure("offline_opt.plant.fitting")
    False
    """
    seen: dict[str, Path] = {}
    todo = list(modules)
    while todo:
        module = todo.pop()
        path = _module_path(module)
        if module in seen or path is None:
            continue
        seen[module] = path
        todo += sorted(_imported(module, path))
    return sorted(seen)


@functools.lru_cache(maxsize=None)
def code_digest(*modules: str) -> str:
    """SHA-256 over the sources of :func:`module_closure` of ``modules`` (names and bytes)."""
    h = hashlib.sha256()
    for module in module_closure(*modules):
        h.update(module.encode() + b"\0" + _module_path(module).read_bytes())
    return h.hexdigest()


class TabulatedAsd:
    """An ASD known only at given frequency grids: called with one of them (the same array values), it
    returns the stored values; with anything else it raises, so a fit run on it reads only what was hashed.

    >>> import numpy as np
    >>> g = np.array([1.0, 2.0])
    >>> TabulatedAsd([g], [np.array([3.0, 4.0])])(g.copy())
    array([3., 4.])
    """

    def __init__(self, grids, values):
        self._table = [(np.asarray(g, float), np.asarray(v, float)) for g, v in zip(grids, values)]

    def __call__(self, f):
        f = np.asarray(f, float)
        for grid, values in self._table:
            if grid.shape == f.shape and np.array_equal(grid, f):
                return values.copy()
        raise RuntimeError("a fit asked for its ASD away from the grids of fitting.evaluation_grids: "
                           "the fit cache's key would not cover that input")


@dataclasses.dataclass(frozen=True)
class FitSpec:
    """One fit to make: its name, the ASD (a callable of f in Hz) and fit_asd's keyword arguments."""

    name: str
    asd: Callable
    params: dict

    @functools.cached_property
    def grids(self) -> tuple[np.ndarray, ...]:
        from .fitting import evaluation_grids

        return evaluation_grids(self.params.get("band_hz", (1e-2, 1e2)), self.params.get("per_decade", 40))

    @functools.cached_property
    def values(self) -> tuple[np.ndarray, ...]:
        return tuple(np.asarray(self.asd(g), float) for g in self.grids)

    def key(self) -> str:
        """The entry's name: a hash of everything the fit depends on (the module's docstring)."""
        import scipy

        h = self._named_hash()
        for a in (*self.grids, *self.values):
            h.update(f"{a.dtype.str}{a.shape}".encode() + np.ascontiguousarray(a).tobytes())
        h.update(code_digest(*FIT_MODULES).encode())
        h.update(f"numpy {np.__version__} scipy {scipy.__version__} format {FORMAT} blas {blas_kernels()}".encode())
        return h.hexdigest()

    def _named_hash(self):
        """A SHA-256 begun with the fit's name and arguments (both keys start so)."""
        h = hashlib.sha256()
        h.update(json.dumps({"name": self.name, "params": self.params}, sort_keys=True, default=repr).encode())
        return h

    def input_key(self) -> str:
        """A shipped entry's name: a hash of what the fit is of (its name, its arguments, and its points and
        the ASD's values there, as log10 rounded to 1e-6 and 1e-3), not of the code or the libraries.

        Rounded, because the models' values themselves differ in their last bits between BLAS kernels (the
        ground's and xi's, seen); two kernels' values, 1e-16 apart, round alike but for a chance of about 1e-9
        a fit.  :func:`load_shipped` then holds the values to the stored ones within :data:`SHIPPED_RTOL`.
        """
        h = self._named_hash()
        for a, decimals in [(g, 6) for g in self.grids] + [(v, 3) for v in self.values]:
            r = np.round(np.log10(np.asarray(a, float)), decimals) + 0.0  # + 0.0: no negative zero
            h.update(f"{r.shape}".encode() + np.ascontiguousarray(r).tobytes())
        h.update(f"format {FORMAT}".encode())
        return h.hexdigest()

    def make(self):
        """Fit it, on the table of its hashed values."""
        from .fitting import fit_asd

        return fit_asd(self.name, TabulatedAsd(self.grids, self.values), **self.params)


@functools.lru_cache(maxsize=1)
def blas_kernels() -> str:
    """The BLAS and LAPACK libraries loaded (numpy's and scipy's), each with its version and the kernels it chose.

    >>> "openblas" in blas_kernels() or blas_kernels() == "unknown"
    True
    """
    import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS is loaded with its linalg)

    try:
        from threadpoolctl import threadpool_info
    except ImportError:  # the key then leaves the kernels out, as before
        return "unknown"
    found = sorted({f"{i.get('internal_api')} {i.get('version')} {i.get('architecture')}" for i in threadpool_info()
                    if i.get("user_api") == "blas"})
    return "; ".join(found) or "unknown"


def _read(path: Path):
    """(the entry's AsdFit, the values a shipped entry holds: [] in a cache entry), or (None, None)."""
    from .fitting import AsdFit

    try:
        with np.load(path, allow_pickle=False) as z:
            fit = AsdFit(str(z["name"]), z["zeros"], z["poles"], float(z["gain"]),
                         tuple(float(v) for v in z["band_hz"]), z["f_hz"], z["target"], float(z["worst_db"]))
            return fit, [z[k] for k in sorted(z.files) if k.startswith("values_")]
    except (OSError, KeyError, ValueError):  # absent, or unreadable
        return None, None


def entry_bytes(fit, spec=None) -> bytes:
    """An entry's file content (the cache's layout; with ``spec``, a shipped entry: its values too)."""
    buf = io.BytesIO()
    extra = {} if spec is None else {f"values_{i}": v for i, v in enumerate(spec.values)}
    np.savez(buf, name=np.array(fit.name), zeros=fit.zeros, poles=fit.poles, gain=np.array(fit.gain),
             band_hz=np.array(fit.band_hz), f_hz=fit.f_hz, target=fit.target, worst_db=np.array(fit.worst_db),
             **extra)
    return buf.getvalue()


def load(key: str):
    """The stored fit of ``key`` (an AsdFit), or None when there is none or it cannot be read."""
    where = cache_dir()
    if where is None:
        return None
    return _read(where / f"{key}.npz")[0]  # None: fit again (and replace it)


def shipped_error_db(spec, fit) -> float:
    """The worst error (dB) of ``fit`` against ``spec``'s ASD on the fit's dense check grid."""
    f_chk, values = spec.grids[1], spec.values[1]
    return float(np.max(np.abs(20 * np.log10(np.abs(fit.response(f_chk)) / values))))


def load_shipped(spec):
    """The shipped fit of ``spec`` (offline_opt/configs/fits/), or None: none shipped, ETISO_NO_SHIPPED_FITS
    set, unreadable, another name, values other than ``spec``'s (beyond :data:`SHIPPED_RTOL`), or a response
    that misses its recorded error on them."""
    if os.environ.get("ETISO_NO_SHIPPED_FITS"):
        return None
    fit, stored = _read(SHIPPED_DIR / f"{spec.input_key()}.npz")
    if fit is None or fit.name != spec.name:
        return None
    if len(stored) != len(spec.values) or not all(
            a.shape == b.shape and np.allclose(a, b, rtol=SHIPPED_RTOL, atol=0) for a, b in zip(stored, spec.values)):
        return None
    if not shipped_error_db(spec, fit) <= fit.worst_db + SHIPPED_TOLERANCE_DB:
        return None
    return fit


def store(key: str, fit) -> None:
    """Write the entry (atomically); a cache that cannot be written is not an error."""
    from offline_opt.atomic import write_bytes_atomic

    where = cache_dir()
    if where is None:
        return
    try:
        where.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(where / f"{key}.npz", entry_bytes(fit), overwrite=True)
    except OSError:
        pass


@contextlib.contextmanager
def entry_lock(key: str, wait: bool = True):
    """Hold ``key``'s lock; yields False when ``wait`` is False and another process holds it.

    Yields True without a lock where the cache is off or its folder cannot be written: each process then
    fits on its own.

    >>> with entry_lock("0" * 64) as held:
    ...     held
    True
    """
    import fcntl

    where = cache_dir()
    handle = None
    if where is not None:
        try:
            where.mkdir(parents=True, exist_ok=True)
            handle = open(where / f"{key}.lock", "a")
        except OSError:
            handle = None
    if handle is None:
        yield True
        return
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
    finally:
        handle.close()


def missing(specs) -> list[str]:
    """The names of the specs that have neither a shipped fit nor a stored entry."""
    return [s.name for s in specs if load_shipped(s) is None and load(s.key()) is None]


def fit_all(specs) -> dict:
    """Every spec's fit, by name, in the specs' order: the shipped one if there is one, else read where
    stored, else made and stored.

    A fit that another process is making is skipped and read when it is done, so that processes that need
    the same fits make them side by side, each once.
    """
    done = {s.name: fit for s in specs if (fit := load_shipped(s)) is not None}
    specs_left = [s for s in specs if s.name not in done]
    keys = {s.name: s.key() for s in specs_left}
    pending = {s.name: s for s in specs_left}
    while pending:
        for name, spec in list(pending.items()):
            fit = load(keys[name])
            if fit is None:
                with entry_lock(keys[name], wait=False) as mine:
                    if not mine:  # being made elsewhere: come back to it
                        continue
                    fit = load(keys[name])  # made while this process waited for its turn
                    if fit is None:
                        fit = spec.make()
                        store(keys[name], fit)
            done[name] = fit
            del pending[name]
        if pending:  # all that is left is being made elsewhere: wait for the first, then look again
            with entry_lock(keys[next(iter(pending))]):
                pass
    return {s.name: done[s.name] for s in specs}
