"""The full-order H2 bounds of a design, cached on disk and computed side by side.

The bounds (:mod:`riccati`) take 13-64 s each in 256-bit arithmetic, longer than the whole synthesis.
Two of them depend on the design plant alone (``full_order_h2`` with the Pade delay, and without it on
the physical plant), the third also on the design's theta loop (``x_loop_h2``).  So each is stored under
a hash of exactly what it is computed from (the plant's matrices, the filters', the delay, the
precision and the code), and the ones not found run at the same time in forked
processes.

The cache lives beside the fits' (:func:`offline_opt.plant.fit_cache.cache_dir`: ``$ETISO_CACHE_DIR/bounds``,
default ``$XDG_CACHE_HOME/et-isolation/bounds``; ``ETISO_NO_CACHE=1`` turns it off).  The key also holds
the bytes of this module and of :mod:`riccati`, so a change of the computation reads no old entry.  An
entry that cannot be read is said and computed again; entries are written atomically, so a crash leaves
none half-written.

Examples
--------
>>> import numpy as np
>>> a = entry_key("demo", [np.eye(2)], {"delay_s": 0.0})
>>> a == entry_key("demo", [np.eye(2)], {"delay_s": 0.0}), a == entry_key("demo", [2 * np.eye(2)], {"delay_s": 0.0})
(True, False)
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from offline_opt.atomic import write_text_atomic
from offline_opt.plant.fit_cache import cache_dir



def _code_digest() -> str:
    """The whole package's code: a bound depends on riccati and sampled_bound, and through the plant's own
    methods on statespace, genplant and the models, which riccati's import statements do not show (only
    these two files, once, missed a change of statespace)."""
    from offline_opt.plant.fit_cache import _code_digest as package_digest

    return package_digest()


def entry_key(kind: str, arrays, params: dict) -> str:
    """A hash of the bound's kind, its inputs' exact bytes (dtype and shape included) and its parameters."""
    h = hashlib.sha256(f"{kind}|{_code_digest()}|{json.dumps(params, sort_keys=True)}".encode())
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:32]


def _plant_arrays(gp) -> list:
    return [gp.ss.A, gp.ss.B, gp.ss.C, gp.ss.D]


def _filter_arrays(filters) -> list:
    return [m for k in filters for m in (k.A, k.B, k.C, k.D)]


def _read(path: Path):
    try:
        return json.loads(path.read_text())["value"]
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"etiso: bounds cache {path}: unreadable ({exc}); computing it again", file=sys.stderr)
        return None


def _write(path: Path, kind: str, value) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, json.dumps({"kind": kind, "value": value}, default=float),
                          overwrite=True)
    except OSError as exc:  # a read-only home is no reason to lose the design
        print(f"etiso: bounds cache {path}: not written ({exc})", file=sys.stderr)


def _call(job):
    fn, args = job
    try:
        return fn(*args), None
    except (ValueError, np.linalg.LinAlgError) as exc:
        return None, str(exc)


def design_bounds(gp_design, gp, filters_scaled, delay_s: float, jobs: int = 2, fs: float | None = None) -> dict:
    """{name: (result dict or None, error or None, cached)} for "full", "no_delay", "x_loop" and, given the
    node rate ``fs``, "sampled" (:func:`offline_opt.synthesis.sampled_bound.sampled_h2_bound` on ``gp``).

    ``filters_scaled`` = [H_theta, K_theta, H_x, K_x] in P's units; the x loop's bound sees the first two.
    Those not in the cache run in up to ``jobs`` forked processes at once.
    """
    from .riccati import PREC_BITS, full_order_h2, x_loop_h2
    from .sampled_bound import sampled_h2_bound

    plan = {  # the longest first (OmniSens: 64, 31 and 13 s), so two processes finish together
        "x_loop": (x_loop_h2, (gp_design, filters_scaled, delay_s),
                   _plant_arrays(gp_design) + _filter_arrays(filters_scaled[:2])),
        "full": (full_order_h2, (gp_design, delay_s), _plant_arrays(gp_design)),
        "no_delay": (full_order_h2, (gp,), _plant_arrays(gp)),
    }
    if fs is not None:
        plan["sampled"] = (sampled_h2_bound, (gp, fs), _plant_arrays(gp))
    out, todo, root = {}, [], cache_dir("bounds")
    for name, (fn, args, arrays) in plan.items():
        params = {"delay_s": 0.0 if name == "no_delay" else float(delay_s), "prec_bits": PREC_BITS}
        if name == "sampled":
            params = {"fs": float(fs), "prec_bits": PREC_BITS}
        path = None if root is None else root / f"{name}-{entry_key(name, arrays, params)}.json"
        value = None if path is None else _read(path)
        if value is not None:
            out[name] = (value, None, True)
        else:
            todo.append((name, path, (fn, args)))
    if len(todo) > 1 and jobs > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=multiprocessing.get_context("fork")) as pool:
            results = list(pool.map(_call, [job for _, _, job in todo]))
    else:
        results = [_call(job) for _, _, job in todo]
    for (name, path, _), (value, error) in zip(todo, results):
        if value is not None and path is not None:
            _write(path, name, value)
        out[name] = (value, error, False)
    return out
