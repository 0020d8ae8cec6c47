"""Write the shipped configurations' colouring fits to ``offline_opt/configs/fits/`` (or check them).

Why: a fit is bit-different under each BLAS kernel, and below its band, where it extrapolates, two kernels'
fits can be many times apart; BRS-T360's cost lies half there.  Shipped as data, the fits give every machine
the same P (offline_opt/plant/fit_cache.py, "Shipped fits come first"; docs/optimiser.md).

Usage::

    python scripts/ship_fits.py           # add what is missing, remove what no shipped configuration uses
    python scripts/ship_fits.py --check   # exit 1, naming them, if a shipped configuration's fit is not shipped

An entry that is shipped already and still valid is kept as it is, whatever machine runs this, so running it
again never changes a design.  A missing one is read from the fit cache (``ETISO_CACHE_DIR``) or made on this
machine's kernels.  Every file is written atomically; nothing else in the folder is touched.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="only check that every shipped configuration's fit is shipped")
    args = ap.parse_args(argv)

    from offline_opt.atomic import write_bytes_atomic
    from offline_opt.models.configuration import NAMED, load_configuration
    from offline_opt.plant import fit_cache
    from offline_opt.plant.genplant import fit_specs

    specs = {}
    for name in NAMED:
        for spec in fit_specs(load_configuration(name)):
            specs.setdefault(spec.input_key(), (name, spec))
    absent = [(name, spec) for key, (name, spec) in specs.items() if fit_cache.load_shipped(spec) is None]
    if args.check:
        for name, spec in absent:
            print(f"ship_fits: {name}: fit {spec.name} is not shipped (or fails its check) in {fit_cache.SHIPPED_DIR}",
                  file=sys.stderr)
        return 1 if absent else 0
    os.environ["ETISO_NO_SHIPPED_FITS"] = "1"  # what is fitted here comes from the cache or this machine
    fit_cache.SHIPPED_DIR.mkdir(parents=True, exist_ok=True)
    for name, spec in absent:
        fit = fit_cache.fit_all([spec])[spec.name]  # one at a time: two configurations' fits can share a name
        path = fit_cache.SHIPPED_DIR / f"{spec.input_key()}.npz"
        write_bytes_atomic(path, fit_cache.entry_bytes(fit, spec), overwrite=True)
        print(f"ship_fits: {name}: {spec.name} -> {path.relative_to(ROOT)}")
    del os.environ["ETISO_NO_SHIPPED_FITS"]
    stale = [p for p in fit_cache.SHIPPED_DIR.glob("*.npz") if p.stem not in specs]
    for p in stale:
        p.unlink()
        print(f"ship_fits: removed {p.relative_to(ROOT)} (no shipped configuration uses it)")
    still = [spec.name for _, spec in specs.values() if fit_cache.load_shipped(spec) is None]
    if still:
        print(f"ship_fits: written but failing their check: {', '.join(still)}", file=sys.stderr)
        return 1
    print(f"ship_fits: {len(specs)} fits shipped for {', '.join(NAMED)} ({len(absent)} new, {len(stale)} removed)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
