"""In-process delivery, the recorder's bytes and real-time scheduling (issue 16).

* the CDR that :mod:`offline_opt.runtime.cdr` writes is rmw_fastrtps's, padding zeroed;
* the recorder's one-pack MCAP write gives the file that rosbags' Writer gives;
* a lockstep run's bag holds the same bytes with and without in-process delivery;
* a subscriber in another process receives every message of a composed run;
* ``--rt-priority`` on a system that refuses it runs and says so.
"""
import ctypes
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from tests.nodes.test_ros_graph import FS, read_all, report_of, run_sim

pytestmark = pytest.mark.ros

LAYOUTS = [("plant_sim", ("x", "theta"), ("m", "rad"), 1), ("hoqi_sensor", ("x",), ("m",), 3),
           ("ground_playback", ("x", "theta"), ("m", "rad"), 256), ("controller", ("force_x", "torque_y"), ("N", "N m"), 1),
           ("", (), (), 0), ("abc", ("a", "bb", "ccc", "dddd"), ("u", "vv", "www", "xxxx"), 2)]


@pytest.mark.parametrize("frame_id, channels, units, n", LAYOUTS)
def test_the_encoder_writes_what_rmw_serialises_with_the_padding_zeroed(frame_id, channels, units, n):
    from msgs_schema.msg import SampleBlock
    from rclpy.serialization import deserialize_message, serialize_message

    from et_isolation_nodes import common
    from offline_opt.runtime import cdr

    values = list(np.random.default_rng(7).normal(size=n * len(channels)))
    msg = common.make_block(SampleBlock, 0, FS, channels, units, [0.0] * len(channels), frame_id)
    common.fill_block(msg, 98765, FS, values, n)
    raw = serialize_message(msg)
    canonical, first, count = cdr.BlockCanonicaliser()(raw)
    encoded = cdr.BlockEncoder(frame_id, channels, units, FS).encode(98765, cdr.stamp_of(98765, FS), n, values)
    assert canonical == encoded and (first, count) == (98765, n) == cdr.block_extent(raw)
    back = deserialize_message(encoded, SampleBlock)  # rclpy reads our bytes as the message
    assert list(back.data) == values and back.first_index == 98765 and list(back.channels) == list(channels)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)


def test_dds_is_asked_for_outside_subscribers_at_the_first_publish_and_then_at_most_every_period(monkeypatch):
    from et_isolation_nodes import common

    class Pub:
        asked = 0
        count = 0

        def get_subscription_count(self):
            self.asked += 1
            return self.count

    now = [100.0]
    monkeypatch.setattr(common.time, "perf_counter", lambda: now[0])
    pub = Pub()
    outside = common.OutsideSubscribers(pub, every_s=0.01)
    pub.count = 1  # matched before the first publish (a run that awaits it): that publish goes on DDS
    assert outside() and pub.asked == 1
    pub.count = 0
    now[0] += 0.005
    assert outside() and pub.asked == 1  # within the period: the answer kept
    now[0] += 0.006
    assert not outside() and pub.asked == 2


def test_the_raw_subscribers_come_after_the_chain_in_publishing_order():
    """The recorder (raw) is off the command's path: every plain callback of a chain first, then the raw ones."""
    from et_isolation_nodes.intra_process import Bus

    bus, seen = Bus({"/sensor", "/command"}), []
    bus.subscribe("/sensor", lambda raw: seen.append(("recorder", raw)), raw=True)  # subscribed first
    bus.subscribe("/sensor", lambda m: (seen.append(("controller", m)), bus.publish("/command", m + 1, str)))
    bus.subscribe("/command", lambda m: seen.append(("plant", m)))
    bus.subscribe("/command", lambda raw: seen.append(("recorder", raw)), raw=True)
    bus.publish("/sensor", 1, str)
    assert seen == [("controller", 1), ("plant", 2), ("recorder", "1"), ("recorder", "2")]


def test_a_canonicaliser_follows_a_change_of_layout():
    from offline_opt.runtime import cdr

    canon = cdr.BlockCanonicaliser()
    a = cdr.BlockEncoder("a", ("x",), ("m",), FS).encode(1, 0, 1, [1.0])
    b = cdr.BlockEncoder("a_longer_name", ("x", "theta"), ("m", "rad"), FS).encode(2, 0, 1, [1.0, 2.0])
    assert canon(a)[1:] == (1, 1) and canon(b)[1:] == (2, 1) and canon(a)[1:] == (1, 1)


def test_the_bus_delivers_breadth_first_in_publishing_order_and_releases_each_message():
    from et_isolation_nodes.intra_process import Bus

    bus, seen, released = Bus({"/a", "/b"}), [], []
    bus.subscribe("/a", lambda m: (seen.append(("a1", m)), m == 0 and bus.publish("/b", "b0", str.upper, released.append)))
    bus.subscribe("/a", lambda m: seen.append(("a2", m)))
    bus.subscribe("/b", lambda raw: seen.append(("b", raw)), raw=True)
    bus.publish("/a", 0, None, released.append)
    bus.publish("/a", 1, None)
    # the second subscriber of /a has message 0 before /b's message, published from inside the first, is delivered;
    # a raw subscriber gets raw_of(message)
    assert seen == [("a1", 0), ("a2", 0), ("b", "B0"), ("a1", 1), ("a2", 1)] and released == [0, "b0"]
    with pytest.raises(ValueError, match="/c"):
        bus.subscribe("/c", print)


def test_the_recorders_write_and_flush_give_the_file_that_rosbags_gives(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from offline_opt.runtime import cdr
    from et_isolation_nodes.recorder import adopt_chunk, append_message, close_chunk, finish_bag
    from offline_opt.analysis.bag_io import typestore_with_schema

    store = typestore_with_schema()
    enc = cdr.BlockEncoder("plant_sim", ("x", "theta"), ("m", "rad"), FS)
    rng = np.random.default_rng(3)
    msgs = [enc.encode(k, cdr.stamp_of(k, FS), 1, list(rng.normal(size=2))) for k in range(40_000)]  # > 1 MiB: chunks
    files = []
    for name, write in (("rosbags", lambda w, c, t, d: w.write(c, t, d)), ("ours", append_message)):
        w = Writer(tmp_path / name / "bag", version=9, storage_plugin=StoragePlugin.MCAP)  # one name: it is inside
        w.open()
        conn = w.add_connection("/platform/motion", "msgs_schema/msg/SampleBlock", typestore=store)
        if name == "ours":
            adopt_chunk(w.storage)
        for k, raw in enumerate(msgs):
            write(w, conn, cdr.stamp_of(k, FS), raw)
            if name == "ours" and k % 5000 == 4999:  # the recorder's flush
                close_chunk(w.storage)
            elif k % 5000 == 4999:
                w.storage.close_chunk()
        for k, raw in enumerate(msgs[:1234]):  # a pending chunk at the end, closed by the bag's close
            write(w, conn, cdr.stamp_of(40_000 + k, FS), raw)
        finish_bag(w) if name == "ours" else w.close()
        files.append(((tmp_path / name / "bag" / "bag.mcap").read_bytes(),
                      (tmp_path / name / "bag" / "metadata.yaml").read_text()))
    assert files[0] == files[1]


def bag_messages(bag):
    """topic -> [(log time, bytes)] in the order written, read by the mcap package (not our reader)."""
    from mcap.reader import make_reader

    out = {}
    (path,) = list(bag.glob("*.mcap"))
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, bytes(message.data)))
    return out


def test_a_lockstep_bag_is_the_same_bytes_with_and_without_in_process_delivery(tmp_path, nominal_filters, etiso,
                                                                              ros_env):
    bags = {}
    for name, extra in (("bus", ()), ("dds", ("--no-intra-process",))):
        report = report_of(run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], tmp_path / name, *extra,
                                   duration=2.0))
        assert (report["intra_process"] is not None) == (name == "bus")
        bags[name] = bag_messages(tmp_path / name)
    assert bags["bus"].keys() == bags["dds"].keys() and "/controller/status" in bags["bus"]
    for topic in bags["bus"]:
        assert bags["bus"][topic] == bags["dds"][topic], topic
    assert len(bags["bus"]["/controller/command"]) == int(2.0 * FS)


LISTENER = textwrap.dedent("""
    import json, sys, rclpy
    from rclpy.executors import SingleThreadedExecutor
    from msgs_schema.msg import SampleBlock
    from et_isolation_nodes import common
    rclpy.init()
    node = rclpy.create_node("outside_listener")
    got = {t: [] for t in sys.argv[2:]}
    for t in got:
        node.create_subscription(SampleBlock, t, lambda m, t=t: got[t].extend(common.block_samples(m)),
                                 common.DATA_QOS)
    n = int(sys.argv[1])
    ex = SingleThreadedExecutor(); ex.add_node(node)
    print("listening", flush=True)
    while any(len(v) < n for v in got.values()):
        ex.spin_once(timeout_sec=0.5)
    print(json.dumps({t: [[i, list(v)] for i, v in s] for t, s in got.items()}), flush=True)
""")


def test_a_subscriber_in_another_process_receives_every_message_of_a_composed_run(tmp_path, nominal_filters, etiso,
                                                                                 ros_env):
    topics = ["/platform/motion", "/controller/command"]
    n = int(2.0 * FS)
    listener = subprocess.Popen([sys.executable, "-c", LISTENER, str(n), *topics], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert listener.stdout.readline().strip() == "listening"
        extra = [a for t in topics for a in ("--await-subscriber", t)]
        report = report_of(run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], tmp_path / "bag", *extra,
                                   duration=2.0))
        out, err = listener.communicate(timeout=60)
    finally:
        listener.kill()
    assert report["intra_process"] is not None, "the run did not use in-process delivery"
    got = json.loads(out.strip().splitlines()[-1])
    recorded = read_all(tmp_path / "bag", "omnisens")
    for topic in topics:
        indices = [i for i, _v in got[topic]]
        assert indices == list(range(n)), topic  # every sample, once, in order
        values = np.array([v for _i, v in got[topic]])
        channels = list(recorded[topic])
        assert np.array_equal(values, np.column_stack([recorded[topic][c] for c in channels])), topic


def test_await_subscriber_names_a_topic_that_is_not_the_graphs(tmp_path, nominal_filters, etiso, ros_env):
    res = run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], tmp_path / "bag",
                  "--await-subscriber", "/no/such/topic", duration=1.0)
    assert res.returncode != 0 and "/no/such/topic" in res.stderr and not (tmp_path / "bag").exists()


def _without_cap_sys_nice():
    """preexec_fn: drop CAP_SYS_NICE from the bounding set, so that a root child cannot get SCHED_FIFO."""
    libc = ctypes.CDLL(None, use_errno=True)
    PR_CAPBSET_DROP, CAP_SYS_NICE = 24, 23
    if libc.prctl(PR_CAPBSET_DROP, CAP_SYS_NICE, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP, CAP_SYS_NICE)")
    import resource

    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))


def test_rt_priority_on_a_system_that_refuses_it_runs_and_says_so(tmp_path, nominal_filters, etiso, ros_env):
    cmd = etiso + ["sim", "omnisens", "--filters", str(nominal_filters["omnisens"]), "--duration", "1.0",
                   "--bag", str(tmp_path / "bag"), "--json", "--rt-priority", "20"]
    res = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=240,
                         preexec_fn=_without_cap_sys_nice if os.geteuid() == 0 else None)
    report = report_of(res)
    sched = report["scheduling"]
    assert sched["policy"] == "SCHED_OTHER" and "SCHED_FIFO priority 20 refused" in sched["refused"]
    assert res.stderr.count("SCHED_FIFO priority 20 refused") == 1  # said once
    assert report["commands"] == int(1.0 * FS)


def test_rt_priority_where_it_is_allowed_runs_the_graph_under_sched_fifo(tmp_path, nominal_filters, etiso, ros_env):
    try:
        probe = subprocess.run([sys.executable, "-c", "import os; os.sched_setscheduler(0, os.SCHED_FIFO, "
                                                      "os.sched_param(1))"], capture_output=True, timeout=30)
    except OSError:
        pytest.skip("no SCHED_FIFO probe")
    if probe.returncode != 0:
        pytest.skip("this system refuses SCHED_FIFO (the refusal test covers it)")
    report = report_of(run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], tmp_path / "bag",
                               "--rt-priority", "5", "--cpus", "0", duration=1.0))
    assert report["scheduling"] == {"policy": "SCHED_FIFO", "priority": 5, "cpus": [0], "refused": None}


def test_bad_cpus_are_refused_with_the_option_named(tmp_path, nominal_filters, etiso, ros_env):
    res = run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], tmp_path / "bag", "--cpus", "one",
                  duration=1.0)
    assert res.returncode != 0 and "--cpus" in res.stderr and not (tmp_path / "bag").exists()
