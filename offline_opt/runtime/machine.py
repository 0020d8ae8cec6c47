"""What machine a figure was measured on: the CPU model, the cores, the kernel and the BLAS kernels.

Timing figures differ by about 3x between machines of one kind, so every benchmark prints this beside its
figures (issue 25), and tables from different machines can be put side by side.

>>> info = machine_info()
>>> sorted(info)
['blas_coretype', 'cores', 'cpu_model', 'kernel', 'python']
>>> machine_line().startswith("machine: ")
True
"""
from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """The ``model name`` of /proc/cpuinfo (x86 Linux), else what :mod:`platform` says, else "unknown"."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict:
    """The CPU model, the cores this process may run on, the kernel, Python, and OPENBLAS_CORETYPE if set."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 0
    return {"cpu_model": cpu_model(), "cores": cores, "kernel": platform.release(),
            "python": platform.python_version(), "blas_coretype": os.environ.get("OPENBLAS_CORETYPE", "default")}


def machine_line() -> str:
    """One line for a benchmark's header: ``machine: <cpu>, <n> cores, Linux <kernel>, Python <v>``."""
    m = machine_info()
    blas = "" if m["blas_coretype"] == "default" else f", OPENBLAS_CORETYPE={m['blas_coretype']}"
    return f"machine: {m['cpu_model']}, {m['cores']} cores, Linux {m['kernel']}, Python {m['python']}{blas}"
