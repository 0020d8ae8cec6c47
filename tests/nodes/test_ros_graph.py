"""Integration: real ROS 2 nodes run the graph and the bag is read back independently.

Each run uses its own ROS_DOMAIN_ID and localhost-only discovery.  The bag is
read with rosbags (our reader, offline_opt.analysis.bag_io) and with mcap +
mcap-ros2-support (an independent decoder).
"""
import collections
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import run_python  # noqa: E402

pytestmark = pytest.mark.ros
FS = 1024.0


def run_sim(etiso, env, config, filters, bag, *extra, duration=3.0, seed=0, timeout=240):
    cmd = etiso + ["sim", config, "--filters", str(filters), "--duration", str(duration), "--fs", str(FS),
                   "--seed", str(seed), "--bag", str(bag), "--json", *extra]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)


def report_of(res):
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout)


def sample_topics(config):
    inertial = ["/sensors/omnisens"] if config == "omnisens" else ["/sensors/t360", "/sensors/brs"]
    return ["/ground/motion", "/platform/motion", "/sensors/hoqi", *inertial, "/controller/command"]


def read_all(bag, config):
    from offline_opt.analysis.bag_io import read_channels

    return {t: read_channels(bag, t) for t in sample_topics(config)}


def mcap_counts(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    """Samples per topic and every sample index, decoded by mcap-ros2-support (blocks expanded)."""
    counts, indices = collections.Counter(), collections.defaultdict(list)
    (mcap_file,) = list(bag.glob("*.mcap"))
    with open(mcap_file, "rb") as f:
        for _schema, channel, _message, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if hasattr(msg, "first_index"):
                counts[channel.topic] += msg.samples_per_channel
                assert len(msg.data) == msg.samples_per_channel * len(msg.channels)
                indices[channel.topic].extend(range(msg.first_index, msg.first_index + msg.samples_per_channel))
    return counts, indices


@pytest.fixture(scope="module")
def composed_runs(tmp_path_factory, nominal_filters, etiso):
    """Two composed lockstep runs of OmniSens with one seed, one with another seed."""
    import os

    from tests.conftest import ROOT

    d = tmp_path_factory.mktemp("bags")
    # no ROS_DOMAIN_ID: each `etiso sim` reserves a domain no other run on the machine holds
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    env.update(PYTHONPATH=str(ROOT), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    out = {}
    for name, seed, extra in (("a", 0, ()), ("b", 0, ()), ("c", 1, ()), ("w1", 0, ("--window", "1"))):
        out[name] = (d / name, report_of(run_sim(etiso, env, "omnisens", nominal_filters["omnisens"], d / name,
                                                 *extra, seed=seed)))
    return out


def test_composed_bag_is_complete_and_bounded(composed_runs):
    bag, report = composed_runs["a"]
    n = int(3.0 * FS)
    assert report["commands"] == n and report["samples"] == n
    assert (bag / "metadata.yaml").exists()
    data = read_all(bag, "omnisens")  # rosbags; read_channels raises on any index gap
    for topic, channels in data.items():
        for name, values in channels.items():
            assert values.size == n, (topic, name)
            assert np.all(np.isfinite(values)), (topic, name)
    x, theta = data["/platform/motion"]["x"], data["/platform/motion"]["theta"]
    # Bounded: the platform moves like the ground does (~1e-7 m).  Growth is not judged from 3 s (a mode
    # growing at 0.06 /s gains 20 % in them): the fixture asserts the sampled coupled loop is stable.
    assert np.max(np.abs(x)) < 1e-5 and np.max(np.abs(theta)) < 1e-5
    assert report["status"]["nonfinite_inputs"] == 0 and report["status"]["index_gaps"] == 0


def test_bag_reads_back_with_mcap_ros2_support(composed_runs):
    bag, _ = composed_runs["a"]
    n = int(3.0 * FS)
    counts, indices = mcap_counts(bag)
    for topic in sample_topics("omnisens"):
        assert counts[topic] == n, topic
        assert indices[topic] == list(range(n)), topic


def test_same_seed_same_payloads_other_seed_not(composed_runs):
    """Same seed, same payloads, also granted one sample at a time (--window 1, the strict handshake) instead
    of 64 ahead: the window changes how fast, never what."""
    a, b, c, w1 = (read_all(composed_runs[k][0], "omnisens") for k in ("a", "b", "c", "w1"))
    for topic in a:
        for ch in a[topic]:
            assert np.array_equal(a[topic][ch], b[topic][ch]), (topic, ch)
            assert np.array_equal(a[topic][ch], w1[topic][ch]), (topic, ch, "--window 1")
    assert not np.array_equal(a["/ground/motion"]["x"], c["/ground/motion"]["x"])


def test_ground_in_the_bag_is_the_seeded_model_series(composed_runs):
    from offline_opt.models.configuration import load_configuration
    from et_isolation_nodes.ground_playback import ground_source

    bag, _ = composed_runs["a"]
    recorded = read_all(bag, "omnisens")["/ground/motion"]
    src = ground_source(load_configuration("omnisens"), FS, seed=0)
    expected = np.array([src.next() for _ in range(recorded["x"].size)])
    assert np.array_equal(recorded["x"], expected[:, 0]) and np.array_equal(recorded["theta"], expected[:, 1])


def test_processes_match_composed(tmp_path, nominal_filters, etiso, ros_env):
    """BRS-T360, one process per node through the launcher: same payloads as composed, log lines prefixed."""
    res_p = run_sim(etiso, ros_env, "brs_t360", nominal_filters["brs_t360"], tmp_path / "p", "--processes",
                    duration=2.0)
    report_p = report_of(res_p)
    assert report_p["processes"] and all(code in (0, -signal.SIGINT) for code in report_p["exit_codes"].values())
    res_c = run_sim(etiso, ros_env, "brs_t360", nominal_filters["brs_t360"], tmp_path / "c", duration=2.0)
    report_of(res_c)
    p, c = read_all(tmp_path / "p", "brs_t360"), read_all(tmp_path / "c", "brs_t360")
    for topic in p:
        for ch in p[topic]:
            assert p[topic][ch].size == 2048 and np.array_equal(p[topic][ch], c[topic][ch]), (topic, ch)


def test_realtime_reports_deadlines_and_latency(tmp_path, nominal_filters, etiso, ros_env):
    # --max-lag 60: this test is about the report, not about keeping up (a loaded CI machine may not)
    report = report_of(run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], tmp_path / "rt",
                               "--mode", "realtime", "--max-lag", "60", duration=2.0))
    n = int(2.0 * FS)
    assert report["mode"] == "realtime" and report["samples"] == n and report["commands"] == n
    # every sample is either on time or counted missed (how many depends on the machine, not asserted)
    assert 0 <= report["missed_deadlines"] <= n
    lat = report["latency_ms"]
    assert 0 < lat["median"] <= lat["p99"] <= lat["max"]
    # composed: each sample's whole chain (the recorder's part included) is timed around its grant
    chain = report["chain_ms"]
    assert 0 < chain["median"] <= chain["p99"] <= chain["max"]
    # Paced by the wall clock: a realtime run cannot end before its last sample is due (2 s), however fast
    # the machine.  How much later it ends is the machine's business: no upper bound.
    assert report["wall_s"] >= 2.0 - 1.0 / FS


@pytest.mark.parametrize("case", ["missing_filters", "wrong_fs", "bag_exists", "not_json"])
def test_bad_input_is_refused_before_the_run(tmp_path, nominal_filters, etiso, ros_env, case):
    filters, bag = nominal_filters["omnisens"], tmp_path / "bag"
    if case == "missing_filters":
        filters = tmp_path / "nope.json"
    elif case == "wrong_fs":
        doc = json.loads(nominal_filters["omnisens"].read_text())
        doc["fs_hz"] = 2048.0
        filters = tmp_path / "f.json"
        filters.write_text(json.dumps(doc))
    elif case == "bag_exists":
        bag.mkdir()
        (bag / "keep.txt").write_text("precious")
    else:
        filters = tmp_path / "f.json"
        filters.write_text("{ not json")
    res = run_sim(etiso, ros_env, "omnisens", filters, bag)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and res.stderr.strip().startswith("etiso sim: error:")
    if case == "bag_exists":
        assert (bag / "keep.txt").read_text() == "precious" and sorted(p.name for p in bag.iterdir()) == ["keep.txt"]
    else:
        assert not bag.exists()


@pytest.mark.parametrize("extra, named", [
    (["--excite", "force_x", "--excite", "torque_y", "--excite-kind", "sweep"], "--excite-kind sweep: one channel a run"),
    (["--excite", "force_x", "--excite-kind", "sweep", "--excite-period", "0.0001"], "--excite-period: must be a whole"),
    (["--excite", "torque_y", "--excite-band", "1.0", "600.0"], "--excite-band: expected 0 < f_lo < f_hi <= fs/2"),
    (["--excite", "force_z"], "--excite: force_z: not an excitable channel"),
    (["--excite", "brs_theta", "--excite-amplitude", "1.0e-9"], "--excite: brs_theta: this run has no such sensor"),
    (["--excite", "omnisens_x"], "--excite omnisens_x: give --excite-amplitude"),
    (["--huddle", "t360"], "--huddle t360: the configuration omnisens has no t360"),
    (["--huddle", "omnisens", "--processes"], "--huddle: runs composed only"),
])
def test_a_bad_excitation_or_huddle_is_refused_before_the_run(tmp_path, nominal_filters, etiso, ros_env, extra, named):
    bag = tmp_path / "bag"
    res = run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], bag, *extra)
    assert res.returncode == 2 and named in res.stderr, res.stderr
    assert "Traceback" not in res.stderr and not bag.exists()


def _wait_for_bag_size(bag, size: int, proc, deadline_s: float = 300.0) -> None:
    """Until the bag's MCAP has grown past ``size`` bytes (every topic being recorded), polling the file; the
    run must still be going.  The deadline only turns a hang into a failure."""
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline and proc.poll() is None:
        if sum(p.stat().st_size for p in bag.glob("*.mcap")) >= size:
            return
        time.sleep(0.2)
    assert proc.poll() is None, f"the run ended before the bag reached {size} bytes: {proc.communicate()[1][-2000:]}"
    raise AssertionError(f"the bag did not reach {size} bytes in {deadline_s:g} s")


@pytest.mark.parametrize("processes, sig", [(False, signal.SIGINT), (True, signal.SIGINT), (False, signal.SIGTERM)])
def test_a_signal_closes_the_bag_whole(tmp_path, nominal_filters, etiso, ros_env, processes, sig):
    """Stopped mid-run, the bag is closed at a clean point: every record reads back (both readers), indices from 0.

    A KeyboardInterrupt raised inside the recorder's write once left a torn
    record in a bag that had its metadata.yaml (CI, stop 8).
    """
    bag = tmp_path / "bag"
    cmd = etiso + ["sim", "omnisens", "--filters", str(nominal_filters["omnisens"]), "--duration", "600",
                   "--bag", str(bag)] + (["--processes"] if processes else [])
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # Stop it once every topic is being recorded: the bag file has grown past its first chunks (in separate
    # processes the nodes start one by one, some seconds after the recorder has opened the bag).
    _wait_for_bag_size(bag, 2_000_000, proc)
    proc.send_signal(sig)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err[-2000:]
    assert signal.Signals(sig).name in err
    assert (bag / "metadata.yaml").exists(), err[-2000:]
    data = read_all(bag, "omnisens")
    counts, indices = mcap_counts(bag)
    for topic, channels in data.items():
        n = next(iter(channels.values())).size
        assert n > 100, topic
        assert counts[topic] == n and indices[topic] == list(range(n)), topic


def test_replay_into_a_fresh_controller_reproduces_the_commands(composed_runs, nominal_filters):
    """Issue 5, part 3: the bag's sensor topics into a fresh controller, lockstep: float64-identical commands."""
    from et_isolation_nodes.replay import replay_into_controller

    bag, _ = composed_runs["a"]
    recorded = read_all(bag, "omnisens")["/controller/command"]
    got = replay_into_controller(str(bag), str(nominal_filters["omnisens"]), "omnisens", FS)
    assert got.shape == (recorded["force_x"].size, 2)
    assert np.array_equal(got[:, 0], recorded["force_x"]) and np.array_equal(got[:, 1], recorded["torque_y"])


@pytest.mark.parametrize("case", ["replay-other-filters", "replay-other-sensors", "replay-missing-topics",
                                  "analyze-other-config", "analyze-other-filters"])
def test_a_bag_is_not_mixed_with_another_runs_design(composed_runs, nominal_filters, etiso, ros_env, tmp_path, case):
    """An OmniSens bag: BRS-T360 filters, sensors or model are refused in one line naming both, before
    anything runs (the controller would otherwise wait for topics the bag does not have)."""
    bag, _ = composed_runs["a"]
    omni, brs = str(nominal_filters["omnisens"]), str(nominal_filters["brs_t360"])
    argv, words = {
        "replay-other-filters": (["replay", str(bag), "--filters", brs], ["'brs_t360'", "'omnisens'", "--force"]),
        "replay-other-sensors": (["replay", str(bag), "--filters", omni, "--sensors", "brs_t360"],
                                 ["--sensors", "'brs_t360'", "'omnisens'"]),
        "replay-missing-topics": (["replay", str(bag), "--filters", omni, "--sensors", "brs_t360", "--force"],
                                  ["/sensors/brs", "/sensors/t360"]),
        "analyze-other-config": (["analyze", str(bag), "--out", str(tmp_path / "an"), "--config", "brs_t360"],
                                 ["--config", "'brs_t360'", "'omnisens'"]),
        "analyze-other-filters": (["analyze", str(bag), "--out", str(tmp_path / "an"), "--filters", brs],
                                  ["'brs_t360'", "'omnisens'"]),
    }[case]
    res = subprocess.run(etiso + argv, env=ros_env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, (res.returncode, res.stdout[-500:], res.stderr[-2000:])
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    for w in words:
        assert w in res.stderr, (w, res.stderr)
    assert not (tmp_path / "an").exists()


def test_replay_with_other_filters_reports_each_channel_in_its_unit(composed_runs, nominal_filters, etiso, ros_env):
    doc = json.loads(nominal_filters["omnisens"].read_text())
    doc["filters"]["K_x"]["sos"][0][0] *= 1.5  # another design for the same platform
    other = composed_runs["a"][0].parent / "other_filters.json"
    other.write_text(json.dumps(doc))
    res = subprocess.run(etiso + ["replay", str(composed_runs["a"][0]), "--filters", str(other)], env=ros_env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 1, res.stderr
    assert "force_x" in res.stdout and " N," in res.stdout and "torque_y" in res.stdout and "N m" in res.stdout


def test_ground_from_a_bag_replays_the_recorded_ground(composed_runs):
    from offline_opt.models.configuration import load_configuration
    from et_isolation_nodes.ground_playback import ground_source

    bag, _ = composed_runs["a"]
    recorded = read_all(bag, "omnisens")["/ground/motion"]
    src = ground_source(load_configuration("omnisens"), FS, 0, source="bag", path=str(bag))
    got = np.array([src.next() for _ in range(recorded["x"].size)])
    assert np.array_equal(got[:, 0], recorded["x"]) and np.array_equal(got[:, 1], recorded["theta"])


def test_a_topic_with_the_wrong_type_stops_the_run(tmp_path, nominal_filters, etiso, ros_env):
    """Something else publishes std_msgs/String on /sensors/hoqi: the run does not start, and says so."""
    import sys

    squatter = subprocess.Popen([sys.executable, "-c", (
        "import rclpy, time; from std_msgs.msg import String; rclpy.init(); n = rclpy.create_node('squatter');"
        "p = n.create_publisher(String, '/sensors/hoqi', 10); print('ready', flush=True); time.sleep(120)")],
        env=ros_env, stdout=subprocess.PIPE, text=True)
    try:
        assert squatter.stdout.readline().strip() == "ready"
        # Long enough that discovery of the squatter surely happens during the run (the check runs every
        # tick; a 5 s run once ended before the other participant was seen): it stops at once when it is.
        res = run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], tmp_path / "bag", duration=120.0)
    finally:
        squatter.kill()
    assert res.returncode != 0
    assert "/sensors/hoqi has type std_msgs/msg/String" in res.stderr


def test_a_node_that_fails_under_processes_stops_the_run_and_is_named(tmp_path, nominal_filters, etiso, ros_env,
                                                                      obspy_data):
    bad = tmp_path / "bad.mseed"
    bad.write_bytes(b"this is not MiniSEED at all" * 10)
    res = run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], tmp_path / "bag", "--processes",
                  "--ground", "miniseed", "--ground-path", str(bad), "--ground-response",
                  str(obspy_data / "IUANMO.xml"), duration=1.0)
    assert res.returncode != 0
    assert "node ground_playback exited with code" in res.stderr
    assert "[ground_playback]" in res.stderr and "not a readable MiniSEED file" in res.stderr


def test_the_controller_ramps_no_slower_than_the_filters_allow(tmp_path, nominal_filters, ros_env):
    """A design's engagement.max_ramp_s (offline_opt.synthesis.engagement) shortens a slower ramp_s, on configure."""
    doc = json.loads(nominal_filters["omnisens"].read_text())
    doc["engagement"]["max_ramp_s"] = 0.05
    path = tmp_path / "filters.json"
    path.write_text(json.dumps(doc))
    code = ("import rclpy; rclpy.init(); from et_isolation_nodes.controller import Controller; "
            f"c = Controller({{'filters': {str(path)!r}, 'sensors': 'omnisens', 'fs': 1024.0, 'ramp_s': 1.0}}); "
            "print(c.ramp_s, c.core.ramp_samples); c.destroy_node(); rclpy.shutdown()")
    res = run_python(code, ros_env)
    assert res.stdout.split() == ["0.05", str(round(0.05 * FS))]
    assert "shortened" in res.stderr


def _child_running(parent_pid: int, needle: str) -> int | None:
    """pid of a process under ``parent_pid`` (any depth) whose command line holds ``needle``."""
    import os as _os

    procs = {}
    for d in _os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = open(f"/proc/{d}/stat").read()
                cmd = open(f"/proc/{d}/cmdline", "rb").read().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            procs[int(d)] = (int(stat.rsplit(")", 1)[1].split()[1]), cmd)
    for pid, (_ppid, cmd) in procs.items():
        p, seen = pid, 0
        while p in procs and seen < 10:
            p, seen = procs[p][0], seen + 1
            if p == parent_pid and needle in cmd:
                return pid
    return None


def test_a_killed_recorder_leaves_a_bag_that_repair_makes_whole(tmp_path, nominal_filters, etiso, ros_env):
    """SIGKILL the recorder mid-run (--processes): no metadata.yaml (it never looks whole), the analysis
    refuses it, `etiso bag repair` keeps every sample up to the last flushed chunk (contiguous from 0 on
    every topic, read back by rosbags and by mcap-ros2-support) and keeps the damaged file."""
    bag = tmp_path / "bag"
    cmd = etiso + ["sim", "omnisens", "--filters", str(nominal_filters["omnisens"]), "--duration", "600",
                   "--bag", str(bag), "--processes"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_bag_size(bag, 2_000_000, proc)
    recorder = _child_running(proc.pid, "node recorder")
    assert recorder is not None
    os.kill(recorder, signal.SIGKILL)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode != 0 and "recorder" in err
    assert not (bag / "metadata.yaml").exists()
    res = subprocess.run(etiso + ["analyze", str(bag), "--out", str(tmp_path / "an")], env=ros_env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "metadata.yaml" in res.stderr
    res = subprocess.run(etiso + ["bag", "repair", str(bag), "--config", "omnisens",
                                  "--filters", str(nominal_filters["omnisens"])], env=ros_env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert (bag / "metadata.yaml").exists() and (bag / f"{bag.name}.mcap.damaged").exists()
    data = read_all(bag, "omnisens")
    counts, indices = mcap_counts(bag)
    lengths = {}
    for topic, channels in data.items():
        n = next(iter(channels.values())).size
        assert counts[topic] == n and indices[topic] == list(range(n)), topic
        lengths[topic] = n
    # every topic reaches to within one flush of the others: nothing but the last flush_s is lost
    assert min(lengths.values()) > 1024 and max(lengths.values()) - min(lengths.values()) < 4096, lengths
    again = subprocess.run(etiso + ["bag", "repair", str(bag)], env=ros_env, capture_output=True, text=True)
    assert again.returncode == 2 and "nothing to repair" in again.stderr


def test_a_miniseed_ground_plays_the_record_in_metres(tmp_path, nominal_filters, etiso, ros_env, obspy_data):
    """--ground miniseed for real: IU.ANMO with its response; the bag's x_g is the record in metres
    (obspy's remove_response, resampled to fs), and without --ground-response the run is refused, since
    counts played as metres would be 1e5 m of ground motion."""
    from offline_opt.models.ground_records import miniseed_displacement

    seed, xml = str(obspy_data / "IUANMO.seed"), str(obspy_data / "IUANMO.xml")
    refused = run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], tmp_path / "nobag", "--ground",
                      "miniseed", "--ground-path", seed, duration=1.0)
    assert refused.returncode == 2 and "--ground-response" in refused.stderr and "counts" in refused.stderr
    assert not (tmp_path / "nobag").exists()
    report_of(run_sim(etiso, ros_env, "omnisens", nominal_filters["omnisens"], tmp_path / "bag", "--ground",
                      "miniseed", "--ground-path", seed, "--ground-response", xml, duration=2.0))
    x = read_all(tmp_path / "bag", "omnisens")["/ground/motion"]["x"]
    expected = miniseed_displacement(seed, xml, FS)[:x.size]
    assert x.size == 2048 and np.array_equal(x, expected)
    assert 1e-9 < np.max(np.abs(x)) < 1e-3  # metres of a quiet GSN station, not counts


@pytest.mark.parametrize("fs, extra", [(16384, []), (4096, ["--no-intra-process"])], ids=["in-process", "dds"])
def test_a_realtime_run_that_cannot_keep_up_stops_and_says_so(tmp_path, etiso, ros_env, fs, extra):
    """Realtime for 600 s, with a CPU hog on every core, at a rate the graph cannot keep up with: the run
    must not drift on with growing queues.  It stops once it is --max-lag (0.5 s) behind, exits 1 naming
    the lag, the rate and the misses, and closes the bag whole.  Both pacers: the executor's timer of the
    in-process graph (which keeps up at 4096 Hz even beside the hogs, so it is given 16384 Hz) and the
    runner's thread over DDS.  (The timeout only turns a drift into a failure: without the lag check this
    run went on far past its 600 s.)"""
    import sys

    from offline_opt.export.nominal import nominal_filters_document

    filters = tmp_path / f"filters_{fs}.json"
    filters.write_text(json.dumps(nominal_filters_document("omnisens", float(fs))))
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 2)]
    try:
        res = subprocess.run(etiso + ["sim", "omnisens", "--filters", str(filters), "--mode", "realtime", "--fs",
                                      str(fs), "--duration", "600", "--bag", str(tmp_path / "bag"), "--json", *extra],
                             env=ros_env, capture_output=True, text=True, timeout=300)
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    assert res.returncode == 1, res.stderr[-2000:]
    assert "behind the clock" in res.stderr and "max_lag_s = 0.5 s" in res.stderr and f"{fs} Hz" in res.stderr
    report = json.loads(res.stdout)
    assert report["sim_s"] < 600 and report["missed_deadlines"] > 0
    assert (report["intra_process"] is None) == bool(extra)
    assert (tmp_path / "bag" / "metadata.yaml").exists()


PACING_THREAD = """
import threading, time, rclpy
rclpy.init()
from et_isolation_nodes.sim_runner import SimRunner
runner = SimRunner(10**7, 1024.0, {}, mode="realtime")
published, lock = [], threading.Lock()
real = runner.publish_step
def counting(k, due=None):
    with lock:
        published.append(k)
    real(k, due)
runner.publish_step = counting
runner.start()  # no bus: the pacing thread of its own, granting at 1024 Hz
time.sleep(0.2)
runner.destroy_node()
with lock:
    at_destroy = len(published)
time.sleep(0.2)
print(runner._thread.is_alive(), at_destroy > 0, len(published) - at_destroy)
rclpy.shutdown()
"""


def test_destroying_the_runner_stops_and_joins_its_realtime_pacing_thread(ros_env):
    """The pacing thread publishes through the node's publisher: after destroy_node it has ended, and nothing
    more went out (sim_runner.SimRunner.destroy_node)."""
    res = run_python(PACING_THREAD, ros_env)
    assert res.stdout.split() == ["False", "True", "0"], (res.stdout, res.stderr[-2000:])


def test_the_controllers_status_stamps_the_sample_its_index_names(tmp_path, nominal_filters, ros_env):
    """One formula, one meaning: a status after k commands is of sample k - 1, and its stamp is that sample's
    (cdr.stamp_of), as the blocks' and the grants' are; at fs = 1000.5 Hz too (not an integer rate)."""
    code = ("import rclpy; rclpy.init(); from et_isolation_nodes.controller import Controller; "
            "from offline_opt.runtime.cdr import stamp_of; "
            f"c = Controller({{'filters': {str(nominal_filters['omnisens'])!r}, 'sensors': 'omnisens', 'fs': 1024.0}}); "
            "out = []\n"
            "for fs, k in ((1024.0, 2048), (1000.5, 7)):\n"
            "    c.fs, c.k = fs, k; m = c.status()\n"
            "    out.append((m.index, m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == stamp_of(m.index, fs)))\n"
            "print(out); c.destroy_node(); rclpy.shutdown()")
    res = run_python(code, ros_env)
    assert res.stdout.strip() == "[(2047, True), (6, True)]"
