"""`etiso bag repair` on a bag whose writer died: the MCAP's name kept, readable by rosbags, a stop reason."""
import shutil
import subprocess

import numpy as np
import pytest


def _truncated_bag(tmp_path, folder: str, mcap_stem: str):
    """A rosbags-written bag of 4000 messages (several chunks), its MCAP renamed and cut, metadata.yaml gone."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    Float64 = store.types["std_msgs/msg/Float64MultiArray"]
    written = tmp_path / "written"
    with Writer(written, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/probe", Float64.__msgtype__, typestore=store)
        layout = store.types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        for k in range(4000):
            msg = Float64(layout=layout, data=np.full(128, float(k)))  # 1 kB, so the MCAP has many chunks
            writer.write(conn, k * 1_000_000, store.serialize_cdr(msg, Float64.__msgtype__))
    bag = tmp_path / folder
    bag.mkdir()
    data = (written / "written.mcap").read_bytes()
    (bag / f"{mcap_stem}.mcap").write_bytes(data[: int(len(data) * 0.7)])  # a write cut short
    shutil.rmtree(written)
    return bag


@pytest.mark.parametrize("folder, stem", [("dmg", "sim5"), ("run", "run")])
def test_repair_names_the_mcap_that_is_there_and_the_bag_reads_back(tmp_path, etiso, env, folder, stem):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    bag = _truncated_bag(tmp_path, folder, stem)
    res = subprocess.run(etiso + ["bag", "repair", str(bag)], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    assert (bag / f"{stem}.mcap.damaged").exists() and (bag / f"{stem}.mcap").exists()
    assert f"{stem}.mcap" in (bag / "metadata.yaml").read_text()
    stop = next(line for line in res.stdout.splitlines() if "stopped" in line)
    assert stop.split(":", 1)[1].strip() and not stop.rstrip().endswith(":"), stop
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:  # rosbags follows metadata.yaml to the file
        values = [store.deserialize_cdr(raw, conn.msgtype).data[0] for conn, _t, raw in reader.messages()]
    assert 0 < len(values) < 4000 and np.array_equal(values, np.arange(len(values)))
