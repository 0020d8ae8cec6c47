"""Atomic file output: write to a temporary file beside the target, then rename.

A reader never sees a half-written file under the final name, and an existing
result is never replaced unless the caller says so.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> write_text_atomic(d / "a.json", "{}")
>>> write_text_atomic(d / "a.json", "{}")
Traceback (most recent call last):
...
FileExistsError: ... already exists (pass --force to overwrite)
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _check(path: Path, overwrite: bool) -> None:
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} already exists (pass --force to overwrite)")


def _umask() -> int:
    mask = os.umask(0)  # the only way to read it is to set it; put back at once
    os.umask(mask)
    return mask


def write_bytes_atomic(path, data: bytes, overwrite: bool = False) -> None:
    """Write ``data`` to ``path`` through a temporary file, with the mode a plain ``open`` gives.

    ``mkstemp`` makes its file 0600 whatever the umask; the result is set to 0666 less the
    umask (0644 under 0022), so that a colleague can read a design.
    """
    path = Path(path)
    _check(path, overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text_atomic(path, text: str, overwrite: bool = False) -> None:
    write_bytes_atomic(path, text.encode(), overwrite=overwrite)


def save_figure_atomic(fig, path, overwrite: bool = False, **kwargs) -> None:
    """``fig.savefig`` through a temporary file (format from the suffix)."""
    import io

    path = Path(path)
    _check(path, overwrite)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", **kwargs)
    write_bytes_atomic(path, buf.getvalue(), overwrite=overwrite)
