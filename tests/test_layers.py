"""The house's one-way dependencies (README, "What is here"), each proven.

Statically, from every import statement of every module (lazy imports inside functions included): which
subpackage may import which, and that offline_opt never names rclpy, the messages or et_isolation_nodes.
Dynamically, each module imported in a fresh interpreter (a child forked from a process that has imported
nothing but the standard library, and for the ROS check numpy, scipy and yaml): what it really loads.  The controller node must run on a
hardware-in-the-loop machine with rclpy, the messages and offline_opt.runtime alone.
"""
import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "offline_opt"
FOUNDATIONS = {"errors", "config", "atomic", "statespace"}

#: What each part of offline_opt may import from offline_opt (besides itself).  A subpackage's name stands for
#: all its modules; top-level modules by name.
ALLOWED = {
    "errors": set(),
    "config": {"errors"},
    "atomic": set(),
    "statespace": set(),
    "runtime": {"errors"},
    "models": FOUNDATIONS | {"runtime"},
    "plant": FOUNDATIONS | {"runtime", "models"},
    "synthesis": FOUNDATIONS | {"runtime", "models", "plant", "plotting"},
    "export": FOUNDATIONS | {"runtime", "models", "plant", "synthesis"},
    "analysis": FOUNDATIONS | {"runtime", "models", "plant", "plotting"},
    "plotting": FOUNDATIONS | {"models"},
    "optimize": FOUNDATIONS | {"runtime", "models", "plant", "synthesis", "export", "plotting"},
    "cli": FOUNDATIONS | {"runtime", "models", "plant", "synthesis", "export", "analysis", "plotting", "optimize"},
}
NEVER_IN_OFFLINE_OPT = {"rclpy", "et_isolation_nodes", "msgs_schema", "rosidl_runtime_py", "rosbag2_py"}
HIL_FORBIDDEN = {"scipy", "control", "slycot", "flint", "obspy", "matplotlib", "rosbags", "mcap"}
#: what `etiso node` itself loads of ours: the command's front (argparse, the plugins) and the input error
HIL_OURS = {"offline_opt.cli", "offline_opt.errors"}


def _modules():
    return sorted(".".join(p.relative_to(ROOT).with_suffix("").parts) for p in PACKAGE.rglob("*.py")
                  if p.name != "__init__.py")


def _part(module: str) -> str:
    """offline_opt.plant.genplant -> plant; offline_opt.cli -> cli."""
    return module.split(".")[1]


def _imports(module: str) -> set[str]:
    """Every module this one names in an import statement, anywhere in it, resolved to absolute names."""
    path = ROOT / (module.replace(".", "/") + ".py")
    package = module.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            out.add(name)
            out |= {f"{name}.{a.name}" for a in node.names if (ROOT / f"{name.replace('.', '/')}/{a.name}.py").exists()}
    return out


def test_every_module_belongs_to_a_part_with_rules():
    assert {_part(m) for m in _modules()} <= set(ALLOWED)


@pytest.mark.parametrize("module", _modules())
def test_imports_run_one_way(module):
    part = _part(module)
    for name in _imports(module):
        top = name.split(".")[0]
        assert top not in NEVER_IN_OFFLINE_OPT, f"{module} imports {name}"
        if top == "offline_opt" and name.count("."):
            target = name.split(".")[1]
            assert target == part or target in ALLOWED[part], f"{module} ({part}) imports {name} ({target})"
        if part == "runtime" and top != "offline_opt":
            assert top in sys.stdlib_module_names or top == "numpy", f"{module} imports {name}: runtime is numpy only"


_PROBE = r"""
import json, os, sys
out = {}
preload = [m for m in sys.argv[1].split(",") if m]
for name in preload:  # loaded once before the forks: then no child reports them
    __import__(name)
base = set(sys.modules)  # what the interpreter loaded at start-up (site, .pth hooks), and the preload
out["<preloaded>"] = sorted(base)
for module in sys.argv[2:]:
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            __import__(module)
            loaded = sorted(set(sys.modules) - base)
        except Exception as exc:
            loaded = ["!" + type(exc).__name__ + ": " + str(exc)]
        os.write(w, json.dumps(loaded).encode())
        os._exit(0)
    os.close(w)
    data = b""
    while chunk := os.read(r, 1 << 16):
        data += chunk
    os.waitpid(pid, 0)
    out[module] = json.loads(data)
print(json.dumps(out))
"""


#: Third-party libraries that hold none of NEVER_IN_OFFLINE_OPT: the ROS check may load them once before its
#: forks, so that a hundred children do not each import scipy (25 s of the fast tier, where 3 s is left).
NEUTRAL_PRELOAD = ("numpy", "scipy.linalg", "scipy.signal", "scipy.optimize", "scipy.integrate", "scipy.interpolate",
                   "scipy.special", "scipy.sparse", "yaml")


def _loaded(modules, env=None, preload=()) -> dict[str, list[str]]:
    """What importing each module adds to sys.modules in a fresh interpreter (forked from one that has loaded
    the standard library and ``preload`` only)."""
    res = subprocess.run([sys.executable, "-c", _PROBE, ",".join(preload), *modules], capture_output=True,
                         text=True, check=True, cwd=ROOT, env=env, timeout=600)
    out = json.loads(res.stdout)
    preloaded = out.pop("<preloaded>")
    assert not {m.split(".")[0] for m in preloaded} & NEVER_IN_OFFLINE_OPT, "the preload itself loads ROS"
    for module, loaded in out.items():
        assert not loaded[0].startswith("!"), f"{module} does not import: {loaded[0][1:]}"
    return out


def test_no_offline_opt_module_loads_ros_or_the_nodes():
    for module, loaded in _loaded(_modules(), preload=NEUTRAL_PRELOAD).items():
        bad = sorted({m.split(".")[0] for m in loaded} & NEVER_IN_OFFLINE_OPT)
        assert not bad, f"importing {module} loads {bad}"


def test_the_runtime_loads_numpy_and_the_standard_library_only():
    runtime = [m for m in _modules() if _part(m) == "runtime"]
    for module, loaded in _loaded(runtime).items():
        third_party = sorted({m.split(".")[0] for m in loaded} - set(sys.stdlib_module_names) - {"numpy", "offline_opt"})
        assert not third_party, f"importing {module} loads {third_party}"
        ours = sorted(m for m in loaded if m.startswith("offline_opt.") and m != "offline_opt.errors"
                      and not m.startswith("offline_opt.runtime"))
        assert not ours, f"importing {module} loads {ours}"


def test_the_graphs_commands_register_without_ros():
    """etiso's plugin from et_isolation_nodes: its parser needs no rclpy (etiso --help works without ROS)."""
    loaded = _loaded(["et_isolation_nodes.commands"])["et_isolation_nodes.commands"]
    assert "rclpy" not in {m.split(".")[0] for m in loaded}


_CONTROLLER = r"""
import json, sys
base = set(sys.modules)
from offline_opt.cli import main
sys.argv = ["etiso", "node", "controller", "--ros-args", "-p", "filters:=" + sys.argv[1], "-p", "autostart:=true"]
import et_isolation_nodes.common as common
common.spin_until = lambda executor, future: None  # configure and activate, then stop instead of spinning
code = main(sys.argv[1:])
print(json.dumps({"code": code, "loaded": sorted(set(sys.modules) - base)}))
"""


@pytest.mark.ros
def test_the_controller_node_needs_only_rclpy_the_messages_and_the_runtime(ros_env, nominal_filters):
    """A hardware-in-the-loop machine runs `etiso node controller` without scipy, control, flint, obspy or
    matplotlib: started as it is there (configured on a filters file and activated), the node loads rclpy,
    the messages and offline_opt.runtime, nothing else of ours."""
    res = subprocess.run([sys.executable, "-c", _CONTROLLER, str(nominal_filters["omnisens"])], capture_output=True,
                         text=True, cwd=ROOT, env=ros_env, timeout=120)
    report = json.loads(res.stdout.strip().splitlines()[-1])
    assert report["code"] == 0, res.stderr
    tops = {m.split(".")[0] for m in report["loaded"]}
    assert {"rclpy", "msgs_schema"} <= tops
    assert not tops & HIL_FORBIDDEN, sorted(tops & HIL_FORBIDDEN)
    ours = sorted(m for m in report["loaded"] if m.startswith("offline_opt.") and m not in HIL_OURS
                  and not m.startswith("offline_opt.runtime"))
    assert not ours, ours
