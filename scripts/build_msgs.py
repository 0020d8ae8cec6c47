"""Build the msgs_schema interface package into the active virtual environment, without colcon.

The ROS 2 Jazzy wheels ship CMake exports whose include paths point at the
machine they were built on (/opt/python/cp311-cp311/...).  We repoint those
to this interpreter's and numpy's include directories, then configure, build
and install msgs_schema with CMake into the venv prefix.

Run:  .venv/bin/python scripts/build_msgs.py [--force]
Does nothing when the installed package is newer than every .msg file.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "msgs_schema"
WHEEL_PREFIX = re.compile(r"/opt/python/cp311-cp311/(include/python3\.11|lib/python3\.11/site-packages/numpy/_core/include)")


def repoint_exports(prefix: Path) -> int:
    import numpy

    targets = {"include/python3.11": sysconfig.get_paths()["include"],
               "lib/python3.11/site-packages/numpy/_core/include": numpy.get_include()}
    changed = 0
    for path in (prefix / "share").glob("*/cmake/*.cmake"):
        text = path.read_text()
        if "/opt/python/cp311-cp311/" not in text:
            continue
        new = WHEEL_PREFIX.sub(lambda m: targets[m.group(1)], text)
        if new != text:
            path.write_text(new)
            changed += 1
    return changed


def up_to_date(prefix: Path) -> bool:
    marker = prefix / "share" / "msgs_schema" / "package.xml"
    if not marker.exists():
        return False
    sources = list(PKG.glob("msg/*.msg")) + [PKG / "CMakeLists.txt", PKG / "package.xml"]
    return marker.stat().st_mtime >= max(p.stat().st_mtime for p in sources)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="rebuild even if up to date")
    args = ap.parse_args()
    prefix = Path(sys.prefix)
    if prefix == Path(sys.base_prefix):
        sys.exit("build_msgs: run this with the project's virtual environment's python")
    if not args.force and up_to_date(prefix):
        print("build_msgs: msgs_schema is up to date")
        return 0
    if shutil.which("cmake") is None:
        sys.exit("build_msgs: cmake is missing (Debian: apt-get install cmake)")
    print(f"build_msgs: repointed {repoint_exports(prefix)} CMake export file(s)")
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix), CMAKE_PREFIX_PATH=str(prefix),
               PATH=f"{prefix / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
    with tempfile.TemporaryDirectory(prefix="msgs_schema-build-") as build:
        steps = [
            ["cmake", str(PKG), f"-DCMAKE_INSTALL_PREFIX={prefix}", f"-DPython3_EXECUTABLE={sys.executable}",
             "-DBUILD_TESTING=OFF", "-DCMAKE_BUILD_TYPE=Release"],
            ["cmake", "--build", ".", "-j", str(os.cpu_count() or 1)],
            ["cmake", "--install", "."],
        ]
        for cmd in steps:
            res = subprocess.run(cmd, cwd=build, env=env, capture_output=True, text=True)
            if res.returncode != 0:
                sys.stderr.write(res.stdout[-4000:] + res.stderr[-4000:])
                sys.exit(f"build_msgs: '{' '.join(cmd[:2])}' failed with exit code {res.returncode}")
    print(f"build_msgs: msgs_schema installed into {prefix}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
