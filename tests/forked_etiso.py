"""`etiso` runs for the tests that start many short ones: each in a process of its own, forked from one that
has imported the command line once.

A fresh interpreter spends about 1.7 s importing numpy, scipy, the configurations and rclpy before an
`etiso sim` with a bad argument can refuse it; the bad-input table has some thirty of them.  Here a server
process imports ``offline_opt.cli`` (and the graph's commands, when the ROS extra is there) once; every run is
a child forked from it, which calls ``main(argv)`` as the console script does (``sys.exit(main())``) in its
own working directory, with its own stdout and stderr, and exits with main's code.  An exception that main
lets through prints its traceback and exits 1, as the interpreter would.  Nothing a run does reaches the next
one: each child is thrown away.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

_SERVER = r"""
import importlib, json, os, pkgutil, sys, traceback
import offline_opt
from offline_opt.cli import main
def loaded(name):  # the module, or None where its optional extra is not installed
    try:
        return importlib.import_module(name)
    except ImportError:
        return None
# every module of ours (the graph's commands when the ROS extra is there), and what the commands import
# lazily, once: a child that had to import them would spend most of its run there
packages = [offline_opt] + ([loaded("et_isolation_nodes")] if loaded("rclpy") else [])
# a regular package only: run from the checkout, "et_isolation_nodes" may be its folder (a namespace holding
# setup.py, which walking would run), and the child then imports the graph's commands itself
for pkg in [p for p in packages if getattr(p, "__file__", None)]:
    for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
        importlib.import_module(info.name)
for name in sys.argv[1:]:
    loaded(name)
print("ready", flush=True)
for line in sys.stdin:
    req = json.loads(line)
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.chdir(req["cwd"])
            for fd, path in ((1, req["stdout"]), (2, req["stderr"])):
                f = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
                os.dup2(f, fd)
                os.close(f)
            sys.argv = ["etiso", *req["argv"]]
            try:
                code = main(req["argv"])
            except SystemExit as exc:  # argparse's refusals, and sys.exit inside a command
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
                if not isinstance(exc.code, (int, type(None))):
                    print(exc.code, file=sys.stderr)
            except BaseException:
                traceback.print_exc()
                code = 1
        finally:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            finally:
                os._exit(code if isinstance(code, int) else 1)
    _, status = os.waitpid(pid, 0)
    print(json.dumps({"returncode": os.waitstatus_to_exitcode(status)}), flush=True)
"""


#: Libraries that the commands import inside functions (the readers, the fits, the Welch estimate).
LAZY_IMPORTS = ("scipy.signal", "scipy.optimize", "scipy.linalg", "scipy.interpolate", "scipy.integrate", "yaml",
                "obspy", "rosbags.rosbag2", "rosbags.typesys", "mcap.reader", "zstandard")


class ForkedEtiso:
    """Run ``etiso ARGV`` in a child of the server; returns a CompletedProcess as subprocess.run would."""

    def __init__(self, env: dict, root: Path):
        self._proc = subprocess.Popen([sys.executable, "-c", _SERVER, *LAZY_IMPORTS], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, text=True, env=env, cwd=root)
        if self._proc.stdout.readline().strip() != "ready":
            raise RuntimeError("the etiso fork server did not start")
        self._out = Path(tempfile.mkdtemp(prefix="etiso-forked-"))

    def run(self, argv, cwd=None, timeout=300) -> subprocess.CompletedProcess:
        argv = [str(a) for a in argv]
        out, err = self._out / "stdout", self._out / "stderr"
        self._proc.stdin.write(json.dumps({"argv": argv, "cwd": str(cwd or Path.cwd()),
                                           "stdout": str(out), "stderr": str(err)}) + "\n")
        self._proc.stdin.flush()
        reply = self._proc.stdout.readline()
        if not reply:
            raise RuntimeError("the etiso fork server died")
        code = json.loads(reply)["returncode"]
        return subprocess.CompletedProcess(["etiso", *argv], code, out.read_text(), err.read_text())

    def close(self):
        self._proc.stdin.close()
        self._proc.wait(timeout=30)
