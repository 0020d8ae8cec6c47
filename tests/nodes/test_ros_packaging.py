"""The ament packages: msgs_schema is a real interface package, et_isolation_nodes builds with colcon."""
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NODES = ["bag_replay", "brs_sensor", "controller", "ground_playback", "hoqi_sensor", "omnisens_sensor",
         "plant_sim", "recorder", "t360_sensor"]


def test_msgs_schema_is_an_interface_package_and_documents_every_field():
    root = ET.parse(ROOT / "msgs_schema" / "package.xml").getroot()
    assert root.findtext("name") == "msgs_schema"
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    for msg in (ROOT / "msgs_schema" / "msg").glob("*.msg"):
        lines = msg.read_text().splitlines()
        for i, line in enumerate(lines):
            if line.strip() and not line.startswith("#"):
                # every field has a comment block right above it
                assert i > 0 and lines[i - 1].startswith("#"), f"{msg.name}: field {line!r} is not documented"


@pytest.mark.ros
def test_generated_messages_import():
    from msgs_schema.msg import ControllerStatus, SampleBlock, Step

    m = SampleBlock(channels=["x"], units=["m"], samples_per_channel=1, data=[1.0e-9])
    assert m.data[0] == 1.0e-9 and Step().index == 0 and ControllerStatus().state == ""


@pytest.mark.ros
def test_colcon_puts_the_executables_under_lib(tmp_path, env):
    colcon = Path(sys.executable).with_name("colcon")
    if not colcon.exists():
        pytest.skip("colcon-common-extensions is not installed")
    shutil.copytree(ROOT / "et_isolation_nodes", tmp_path / "src" / "et_isolation_nodes")
    res = subprocess.run([str(colcon), "build", "--packages-select", "et_isolation_nodes"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    lib = tmp_path / "install" / "et_isolation_nodes" / "lib" / "et_isolation_nodes"
    assert sorted(p.name for p in lib.iterdir()) == NODES
    share = tmp_path / "install" / "et_isolation_nodes" / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / "et_isolation_nodes").exists()
    # What `ros2 run et_isolation_nodes controller` starts once install/setup.bash is sourced (it puts the
    # package's site-packages on PYTHONPATH): it runs, and refuses a missing filter file, naming it.
    (site,) = (tmp_path / "install" / "et_isolation_nodes" / "lib").glob("python3*/site-packages")
    run_env = dict(env, PYTHONPATH=f"{site}:{env.get('PYTHONPATH', '')}")
    run = subprocess.run([str(lib / "controller"), "--ros-args", "-p", "filters:=/nonexistent/filters.json"],
                         env=run_env, capture_output=True, text=True, timeout=60)
    assert run.returncode != 0 and "/nonexistent/filters.json" in run.stdout + run.stderr
