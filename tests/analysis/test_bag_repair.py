"""`etiso bag repair` on a bag whose writer died: the MCAP's name kept, readable by rosbags, a stop reason."""
import shutil
import subprocess

import numpy as np
import pytest


def _truncated_bag(tmp_path, folder: str, mcap_stem: str, keep_original: bool = False):
    """A rosbags-written bag of 4000 messages (several chunks), its MCAP renamed and cut, metadata.yaml gone
    (the whole bag it was cut from is kept in ``written/`` with ``keep_original``)."""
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
    if not keep_original:
        shutil.rmtree(written)
    return bag


def _messages(bag):
    """[(topic, log time, raw CDR)] of a bag, by rosbags."""
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return [(conn.topic, t, bytes(raw)) for conn, t, raw in reader.messages()]


def _mcap_messages(mcap_file):
    """[(topic, log time, raw CDR)] of an MCAP file, by the mcap package (a reader of its own)."""
    from mcap.reader import make_reader

    with open(mcap_file, "rb") as f:
        return [(ch.topic, m.log_time, bytes(m.data)) for _s, ch, m in make_reader(f).iter_messages()]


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


def test_repair_keeps_every_payload_and_stamp_and_writes_the_run_identity(tmp_path, etiso, env):
    """The repaired bag's messages are the original bag's first ones, byte for byte with their log times (read
    by rosbags and by the mcap package), and --config/--filters are in metadata.yaml's custom_data."""
    import json

    import yaml

    bag = _truncated_bag(tmp_path, "run", "run", keep_original=True)
    filters = tmp_path / "filters.json"
    filters.write_text("{}")
    res = subprocess.run(etiso + ["bag", "repair", str(bag), "--config", "omnisens", "--filters", str(filters)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    original, repaired = _messages(tmp_path / "written"), _messages(bag)
    assert 1000 < len(repaired) < len(original) == 4000
    assert repaired == original[:len(repaired)]
    assert _mcap_messages(bag / "run.mcap") == repaired
    assert f"{len(repaired)} messages kept" in res.stdout
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    run = json.loads(info["custom_data"]["et_isolation.run"])
    assert run == {"config": "omnisens", "filters": str(filters.resolve()), "repaired": True}
    assert info["message_count"] == len(repaired)


def test_repair_refuses_a_whole_bag_unless_forced_and_never_replaces_a_damaged_copy(tmp_path, etiso, env):
    """A bag with its metadata.yaml is refused (exit 2, --force named); forced while an earlier repair's
    .damaged copy is there, refused too, every file as it was; with the copy moved away, --force rebuilds."""
    import hashlib

    bag = _truncated_bag(tmp_path, "run", "run")

    def repair(*extra):
        return subprocess.run(etiso + ["bag", "repair", str(bag), *extra], capture_output=True, text=True,
                              env=env, timeout=120)

    def digest():
        return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(bag.iterdir())}

    assert repair().returncode == 0
    first, before = _messages(bag), digest()
    again = repair()
    assert again.returncode == 2 and "nothing to repair" in again.stderr and "--force" in again.stderr
    forced = repair("--force")
    assert forced.returncode == 2 and "run.mcap.damaged" in forced.stderr and "in the way" in forced.stderr
    assert "Traceback" not in forced.stderr and digest() == before
    (bag / "run.mcap.damaged").rename(tmp_path / "kept.damaged")
    rebuilt = repair("--force")
    assert rebuilt.returncode == 0, rebuilt.stderr
    assert _messages(bag) == first and (bag / "run.mcap.damaged").exists()
