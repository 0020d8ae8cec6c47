"""Integration: the ROS graph behind the instrument chain (omnisens_chain), read back and analysed.

The sensor nodes emit volts through their instruments' responses and ADCs, the controller undoes them with
the filter file's calibration filters, the plant is driven through the DACs; ``etiso analyze`` sets the
recorded platform beside the sampled graph model of the same chain (quantisation included).
"""
import json

import numpy as np
import pytest

from tests.nodes.test_ros_graph import FS, report_of, run_sim

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def chain_filters(tmp_path_factory):
    from offline_opt.export.nominal import nominal_filters_document

    path = tmp_path_factory.mktemp("chain") / "omnisens_chain.json"
    path.write_text(json.dumps(nominal_filters_document("omnisens_chain", FS)))
    return path


def _units(bag, topic):
    """The units of a topic's first block, decoded by mcap-ros2-support (not our reader)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = list(bag.glob("*.mcap"))
    with open(mcap_file, "rb") as f:
        for _s, channel, _m, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=[topic]):
            return list(msg.units)
    raise AssertionError(f"no {topic} in {bag}")


def test_the_controller_reads_the_units_its_filters_read(chain_filters, nominal_filters, ros_env):
    """A controller with calibration filters drops SI blocks and computes from volts; one without drops volts.
    The node itself, fed blocks by hand, in a process of its own."""

    code = """
import sys, rclpy
from msgs_schema.msg import SampleBlock
from et_isolation_nodes import common
from et_isolation_nodes.controller import Controller
rclpy.init()
for filters, good, bad in ((sys.argv[1], "V", "m"), (sys.argv[2], "m", "V")):
    node = Controller({"filters": filters, "sensors": "omnisens", "fs": 1024.0})
    def feed(unit, k):
        for topic in ("/sensors/hoqi", "/sensors/omnisens"):
            units = (unit, unit if unit == "V" else "rad")
            node.on_sensor(topic, common.make_block(SampleBlock, k, 1024.0, ("x", "theta"), units, (1.0e-3, 1.0e-3), "t"))
    feed(bad, 0)
    dropped = (node.k, node.unit_errors)
    feed(good, 0)
    feed(good, 1)
    print(dropped, (node.k, node.unit_errors))
    node.destroy_node()
rclpy.shutdown()
"""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-c", code, str(chain_filters), str(nominal_filters["omnisens"])],
                         env=ros_env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    lines = res.stdout.strip().splitlines()
    assert lines == ["(0, 2) (2, 2)", "(0, 2) (2, 2)"], (lines, res.stderr[-2000:])


@pytest.mark.slow
def test_the_graph_behind_the_chain_speaks_volts_and_follows_its_model(tmp_path, chain_filters, etiso, ros_env):
    import subprocess

    from offline_opt.analysis.bag_io import read_channels

    bag = tmp_path / "bag"
    report = report_of(run_sim(etiso, ros_env, "omnisens_chain", chain_filters, bag, duration=200.0, timeout=900))
    status = report["status"]
    assert status["state"] == "active" and status["saturations"] == 0 and status["nonfinite_inputs"] == 0
    for topic in ("/sensors/hoqi", "/sensors/omnisens"):
        assert _units(bag, topic) == ["V", "V"], topic
    assert _units(bag, "/platform/motion") == ["m", "rad"]
    assert np.all(np.isfinite(read_channels(bag, "/platform/motion")["x"]))
    out = tmp_path / "an"
    res = subprocess.run(etiso + ["analyze", str(bag), "--filters", str(chain_filters), "--out", str(out)],
                         env=ros_env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    asd = json.loads((out / "asd.json").read_text())
    assert any(name.startswith("dac ") for name in asd["sources"]["x"])  # quantisation in the budget
    for loop in ("x", "theta"):
        agreement = asd["agreement"][loop]
        assert abs(agreement["median_db"]) < 1.0, (loop, agreement)
