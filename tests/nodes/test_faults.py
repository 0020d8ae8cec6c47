"""Faults on a running controller node: its sensor input goes stale, NaN and Inf, bad indices, saturation.

The real controller runs as its own process (`etiso node controller`, external inputs, realtime missing
detection); this test is the rig: it publishes the HoQI and OmniSens topics and the step grants sample
by sample, injects the faults, and reads the commands and the status back.
"""
import math
import subprocess
import time

import numpy as np
import pytest

from conftest import run_python  # noqa: E402

pytestmark = pytest.mark.ros

FS = 1024.0
DROP = (500, 530)  # OmniSens silent (its node killed): HoQI and the grants go on
NAN_AT, INF_AT = 1000, 1001
DUPLICATE_AT, DISORDER_AT = 1200, 1300
BIG = (1500, 1520)  # a huge disturbance on the inertial sensor (in band of K_x): the command clips
N = 2200
#: The controller's calibration in the fault test (instrument output per SI unit): not 1, so that a node that
#: ignored it would be seen (x_disp, theta_disp, x_inertial, theta_inertial).
CALIBRATION = (1.0, 1.0, 2.0, 0.5)
RAMP_S = 0.05


@pytest.fixture()
def controller(tmp_path, nominal_filters, etiso, ros_env, monkeypatch):
    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(k, ros_env[k])
    proc = subprocess.Popen(etiso + ["node", "controller", "--ros-args", "-p", f"filters:={nominal_filters['omnisens']}",
                                     "-p", "sensors:=omnisens", "-p", "external_inputs:=true", "-p", "fs:=1024.0",
                                     "-p", "missing_after:=2", "-p", "status_every:=16", "-p", f"ramp_s:={RAMP_S}",
                                     "-p", "force_limit_n:=50.0", "-p", f"calibration:={list(CALIBRATION)}"],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    yield proc
    proc.terminate()
    proc.wait(timeout=20)


class _Rig:
    """The test as the rest of the graph: publishes sample blocks and step grants, hears the controller's
    commands and statuses, and spins its own executor."""

    def __init__(self, name: str, topics, listen=()):
        import rclpy
        from msgs_schema.msg import ControllerStatus, SampleBlock, Step
        from rclpy.experimental import EventsExecutor
        from rclpy.task import Future

        from et_isolation_nodes import common

        self.common, self.SampleBlock, self.Step = common, SampleBlock, Step
        rclpy.init()
        self.node = rclpy.create_node(name)
        self.pubs = {t: self.node.create_publisher(SampleBlock, t, common.DATA_QOS) for t in topics}
        self.step_pub = self.node.create_publisher(Step, common.STEP, common.DATA_QOS)
        self.commands: dict[int, tuple] = {}
        self.statuses = []
        self.node.create_subscription(SampleBlock, common.COMMAND,
                                      lambda m: self.commands.update(common.block_samples(m)), common.DATA_QOS)
        self.node.create_subscription(ControllerStatus, common.STATUS, self.statuses.append, common.DATA_QOS)
        #: the sample indices heard on each topic of ``listen`` (another node's output the test waits for)
        self.heard: dict[str, set] = {t: set() for t in listen}
        for t in listen:
            self.node.create_subscription(
                SampleBlock, t, lambda m, t=t: self.heard[t].update(i for i, _ in common.block_samples(m)),
                common.DATA_QOS)
        self.ex = EventsExecutor()
        self.ex.add_node(self.node)
        self._idle = Future()

    def spin(self, seconds: float) -> None:
        self.ex.spin_until_future_complete(self._idle, timeout_sec=seconds)

    def wait_for(self, ready, what: str, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not ready():
            self.spin(0.1)
        assert ready(), what
        self.spin(1.0)

    def publish(self, topic: str, index: int, values) -> None:
        self.pubs[topic].publish(self.common.make_block(self.SampleBlock, index, FS, ("x", "theta"), ("m", "rad"),
                                                        values, "rig"))

    def grant(self, k: int, complete_before=None, whole_wait_s: float | None = None) -> None:
        """Grant sample k; the command of sample k - 2 is then in (60 s at most: the deadline turns a hang into a
        failure, it paces nothing).

        The controller declares a sample missing when the grant two samples later comes and the sample is not
        complete.  So when ``complete_before(k - 2)`` says sample k - 2 was sent whole, its command (which its
        data alone brings) is awaited *before* grant k: a late retransmit on a busy machine can then never
        turn a whole sample into a missing one.  A sample sent incomplete gets its command from grant k.
        With ``whole_wait_s``, "sent whole" is only what the rig heard (another node's output), which may have
        reached the rig and not yet the controller: discovery matches each pair of endpoints on its own, and a
        clean clone's run waited 60 s for the command of a restarted node's first sample, 2026-12-25.  Then a
        whole sample's command is awaited that long, and after it the grant goes out and brings it as missing.
        """
        whole = k >= 2 and complete_before is not None and complete_before(k - 2)
        if whole and whole_wait_s is None:
            self._await(k - 2)
        elif whole:
            whole = self._await(k - 2, timeout=whole_wait_s, required=False)
        s = self.Step()
        s.index = k
        self.step_pub.publish(s)
        if k >= 2 and not whole:
            self._await(k - 2)

    def await_heard(self, topic: str, j: int) -> None:
        """Wait (60 s at most) until sample j was heard on ``topic``."""
        until = time.monotonic() + 60
        while j not in self.heard[topic] and time.monotonic() < until:
            self.spin(0.005)
        assert j in self.heard[topic], f"no sample {j} on {topic} within 60 s"

    def _await(self, j: int, timeout: float = 60.0, required: bool = True) -> bool:
        until = time.monotonic() + timeout
        while j not in self.commands and time.monotonic() < until:
            self.spin(0.005)
        assert j in self.commands or not required, f"no command for sample {j} within {timeout:g} s"
        return j in self.commands

    def drain(self, n: int) -> np.ndarray:
        """Wait for the commands of samples 0..n-1; all of them, as an array."""
        until = time.monotonic() + 10
        while len(self.commands) < n and time.monotonic() < until:
            self.spin(0.05)
        self.spin(0.5)
        missing = [k for k in range(n) if k not in self.commands]
        assert not missing, f"no command for samples {missing[:10]}..."
        return np.array([self.commands[k] for k in range(n)])

    def close(self) -> None:
        import rclpy

        self.ex.shutdown()  # else the rig's transient-local writers outlive it (common.close_and_shutdown)
        self.node.destroy_node()
        rclpy.shutdown()


def test_the_controller_survives_the_faults(controller, nominal_filters):
    pytest.importorskip("rclpy")
    from et_isolation_nodes import common

    filters_path = nominal_filters["omnisens"]
    rig = _Rig("fault_rig", (common.HOQI, common.OMNISENS))
    try:
        rig.wait_for(lambda: (rig.node.count_subscribers(common.OMNISENS) and rig.node.count_subscribers(common.STEP)
                              and rig.node.count_publishers(common.COMMAND)), "the controller never subscribed")
        rng = np.random.default_rng(3)
        sent = []  # what the controller should have seen per sample (None: missing)
        for k in range(N):
            x = 1e-7 * rng.standard_normal()
            disp = x
            rig.publish(common.HOQI, k, (disp, 0.0))
            if k == DUPLICATE_AT:
                rig.publish(common.HOQI, k, (disp, 0.0))
            if k == DISORDER_AT:
                rig.publish(common.HOQI, k - 50, (disp, 0.0))
            if not DROP[0] <= k < DROP[1]:
                value = math.nan if k == NAN_AT else math.inf if k == INF_AT else 0.1 if BIG[0] <= k < BIG[1] else x
                rig.publish(common.OMNISENS, k, (value, 0.0))
            sent.append(None if DROP[0] <= k < DROP[1] else (disp, 0.0, value, 0.0))
            rig.grant(k, complete_before=lambda j: sent[j] is not None)
        cmd = rig.drain(N - 2)
        statuses = rig.statuses
    finally:
        rig.close()
    assert np.all(np.isfinite(cmd)), "a non-finite command left the controller"
    last = statuses[-1]
    assert last.missing_inputs >= DROP[1] - DROP[0] - 2  # every silent sample seen as missing ...
    assert last.safe_entries >= 1  # ... and the safe state entered
    # the safe state within 10 + 2 control periods of the input going stale: zero output
    assert np.all(cmd[DROP[0] + 12:DROP[1] - 2] == 0.0)
    # recovery, ramped in: the command is back and not zero well after the drop
    assert np.any(cmd[DROP[1] + 100:NAN_AT] != 0.0)
    assert last.nonfinite_inputs == 2 and last.duplicates >= 1 and last.disordered >= 1
    assert last.saturations >= 1 and np.max(np.abs(cmd[BIG[0]:BIG[1], 0])) == pytest.approx(50.0)
    assert last.state == "active"
    # An independent reference (scipy's sosfilt, tests/scipy_controller.py) where the run is linear: from
    # the ramp's end to the drop, and from the ramp's end after the safe state (the filters restarted from
    # rest at the first good sample) to the NaN.  The controller's inputs are the sent values / CALIBRATION.
    from offline_opt.runtime.controller_core import ControllerCore
    from offline_opt.runtime.filter_file import read_filter_file
    from tests.scipy_controller import reference_commands

    design = read_filter_file(filters_path, FS)
    assert design.structure.tilt_sos is not None  # the shipped design subtracts the tilt: the node must too
    ramp = round(RAMP_S * FS) + 1
    for lo, hi in ((0, DROP[0]), (DROP[1], NAN_AT)):
        ref = reference_commands(design.sos, sent[lo:hi], CALIBRATION, design.structure.tilt_sos,
                                 design.structure.actuation)
        assert np.allclose(cmd[lo + ramp:hi], ref[ramp:], rtol=1e-9, atol=1e-12 * np.max(np.abs(ref))), (lo, hi)
    # The node's commands to float64 against the controller's maths offline (anti-windup on, the node's
    # default); and, without anti-windup, the commands of no limit at all once the clipping is over (the
    # filters never saw the clip).  The anti-windup's own recovery: tests/runtime/test_anti_windup.py.

    def offline(limit, anti_windup=True):
        core = ControllerCore(design.sos, FS, force_limit_n=limit, torque_limit_nm=1000.0, ramp_s=RAMP_S,
                              calibration=CALIBRATION, structure=design.structure, anti_windup=anti_windup)
        core.activate()
        return np.array([core.update(v) for v in sent[:N - 2]])

    assert np.array_equal(offline(50.0), cmd)
    unclipped = offline(1e12)
    assert np.max(np.abs(unclipped[BIG[0]:BIG[1], 0])) > 50.0
    within = np.abs(unclipped[:, 0]) <= 50.0
    clear = BIG[1] + int(np.argmax(np.all(np.lib.stride_tricks.sliding_window_view(within[BIG[1]:], 50), axis=1)))
    assert clear < N - 200  # the linear command came back within the limit ...
    # ... and from then on the clipped run without anti-windup is the same
    assert np.array_equal(unclipped[clear:], offline(50.0, anti_windup=False)[clear:])


KILL, RESTART, N_KILL = 400, 460, 1100  # the OmniSens node SIGKILLed at sample 400, a new one from 460


def test_a_killed_sensor_node_is_seen_stale_and_a_restarted_one_is_ramped_back_in(controller, etiso, ros_env):
    """The OmniSens *node* (its own process, fed the platform's motion by the rig) is killed mid-run and
    started again: the controller sees the stale input, goes to its safe state (zero output) and counts
    it, and ramps back in on the new node's samples."""
    pytest.importorskip("rclpy")
    from et_isolation_nodes import common

    def start_sensor():
        return subprocess.Popen(etiso + ["node", "omnisens_sensor", "--ros-args", "-p", "config:=omnisens",
                                         "-p", "fs:=1024.0", "-p", "seed:=4"],
                                env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    sensor = start_sensor()
    # The rig hears the sensor node's output: after the restart, grant k waits for its sample k - 2, and then
    # for that sample's command, so a busy machine's late delivery never turns a sample the new node sent
    # into a missing one (which restarts the ramp: a run under load ended still ramping).
    rig = _Rig("sensor_kill_rig", (common.PLATFORM, common.HOQI), listen=(common.OMNISENS,))

    def graph_ready():
        return (rig.node.count_subscribers(common.PLATFORM) and rig.node.count_publishers(common.OMNISENS)
                and rig.node.count_subscribers(common.STEP))

    try:
        rig.wait_for(graph_ready, "no OmniSens node on the graph (first start)")
        rng = np.random.default_rng(5)
        status_at_restart = None
        for k in range(N_KILL):
            if k == KILL:
                sensor.kill()  # SIGKILL: no goodbye on the graph, the samples just stop
                sensor.wait(timeout=20)
            if k == RESTART:
                sensor = start_sensor()
                rig.wait_for(graph_ready, "no OmniSens node on the graph (restarted)")
                status_at_restart = len(rig.statuses)
            x = 1e-7 * rng.standard_normal()
            rig.publish(common.PLATFORM, k, (x, 0.0))
            rig.publish(common.HOQI, k, (x, 0.0))
            if k >= RESTART + 2:
                rig.await_heard(common.OMNISENS, k - 2)
            rig.grant(k, complete_before=lambda j: j >= RESTART and j in rig.heard[common.OMNISENS], whole_wait_s=5.0)
        cmd = rig.drain(N_KILL - 2)
        statuses = rig.statuses
    finally:
        rig.close()
        sensor.kill()
        sensor.wait(timeout=20)
    assert np.all(np.isfinite(cmd))
    assert np.any(cmd[KILL - 100:KILL - 2] != 0.0)  # the loop was running before the kill
    # stale within 10 control periods (missing_after = 2 grants, +2 of slack): the safe state, zero output
    assert np.all(cmd[KILL + 12:RESTART] == 0.0)
    last = statuses[-1]
    assert last.missing_inputs >= RESTART - KILL - 2 and last.safe_entries >= 1
    # The new node's samples bring the loop back, ramped: a gain between 0 and 1 on the way, then 1.
    after = statuses[status_at_restart:]
    assert any(0.0 < s.gain < 1.0 for s in after), [round(s.gain, 3) for s in after]
    assert last.state == "active" and last.gain == 1.0
    assert np.any(cmd[RESTART + 200:] != 0.0)


def test_a_sensor_started_late_begins_at_the_first_sample_it_is_sent(ros_env):
    """Restarted after more than a history's depth of samples, a sensor node is sent sample 12 345 first:
    it must publish from there, not wait for sample 0 forever."""
    code = ("import rclpy; rclpy.init(); from msgs_schema.msg import SampleBlock; from et_isolation_nodes import common; "
            "from et_isolation_nodes.omnisens_sensor import OmnisensSensor; n = OmnisensSensor({}); out = []; "
            "n.pub.publish = lambda k, v, n_=1: out.append(k); "
            "[n.on_platform(common.make_block(SampleBlock, k, 1024.0, ('x', 'theta'), ('m', 'rad'), (0.0, 0.0), 'rig')) "
            "for k in (12345, 12346, 12347)]; print(out); n.destroy_node(); rclpy.shutdown()")
    res = run_python(code, ros_env)
    assert res.stdout.strip() == "[12345, 12346, 12347]"


@pytest.mark.parametrize("allow_network,expected", [(False, "LOCALHOST"), (True, "SUBNET")])
def test_dds_stays_on_this_machine_unless_told(tmp_path, nominal_filters, monkeypatch, allow_network, expected):
    """`etiso sim` puts DDS discovery on localhost whatever the caller's environment says; leaving the
    machine takes --allow-network (allow_network=True)."""
    pytest.importorskip("rclpy")
    import os

    from et_isolation_nodes import sim

    seen = {}
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    monkeypatch.setenv("ROS_DOMAIN_ID", "77")
    monkeypatch.setattr(sim, "_run_composed", lambda *a, **k: seen.update(
        range=os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]) or {})
    sim.run_sim("omnisens", str(nominal_filters["omnisens"]), 1.0, 1024.0, 0, str(tmp_path / "bag"),
                allow_network=allow_network)
    assert seen["range"] == expected


def test_a_block_delivered_twice_is_recorded_once(ros_env, tmp_path):
    """A transient-local history re-sent after a re-match (CI, stop 19: /platform/motion held sample 0
    twice) must not put a sample in the bag twice; the recorder says how many it dropped."""
    bag = tmp_path / "bag"
    code = ("import rclpy; rclpy.init(); from rclpy.serialization import serialize_message; "
            "from msgs_schema.msg import SampleBlock; from et_isolation_nodes import common; "
            "from et_isolation_nodes.recorder import Recorder; "
            f"r = Recorder({{'bag': {str(bag)!r}, 'topics': ['/platform/motion']}}); "
            "raw = lambda k: serialize_message(common.make_block(SampleBlock, k, 1024.0, ('x', 'theta'), "
            "('m', 'rad'), (float(k), 0.0), 'rig')); "
            "[r.on_message('/platform/motion', raw(k)) for k in (0, 0, 1, 2, 1, 3)]; "
            "print(r.duplicates); r.close(); r.destroy_node(); rclpy.shutdown()")
    res = run_python(code, ros_env)
    assert res.stdout.strip() == "{'/platform/motion': 2}"
    assert "re-delivered blocks dropped" in res.stderr and "/platform/motion 2" in res.stderr
    from offline_opt.analysis.bag_io import read_channels

    x = read_channels(bag, "/platform/motion")["x"]
    assert x.tolist() == [0.0, 1.0, 2.0, 3.0]


def test_a_block_that_partly_overlaps_what_is_written_keeps_its_new_samples(ros_env, tmp_path):
    """A re-delivered block of samples 2-5 after 0-3 are written: samples 4 and 5 go in the bag (once), with
    their own index and stamp; only a block wholly written before is a duplicate."""
    bag = tmp_path / "bag"
    code = ("import rclpy; rclpy.init(); from rclpy.serialization import serialize_message; "
            "from msgs_schema.msg import SampleBlock; from et_isolation_nodes import common; "
            "from et_isolation_nodes.recorder import Recorder; "
            f"r = Recorder({{'bag': {str(bag)!r}, 'topics': ['/platform/motion']}}); "
            "block = lambda k, n: common.fill_block(common.make_block(SampleBlock, k, 1024.0, ('x', 'theta'), ('m', 'rad'), "
            "(0.0, 0.0), 'rig'), k, 1024.0, [v for i in range(k, k + n) for v in (float(i), -float(i))], n); "
            "raw = lambda k, n: serialize_message(block(k, n)); "
            "[r.on_message('/platform/motion', raw(k, n)) for k, n in ((0, 4), (2, 4), (1, 2), (6, 1))]; "
            "print(r.duplicates, r.trimmed); r.close(); r.destroy_node(); rclpy.shutdown()")
    res = run_python(code, ros_env)
    assert res.stdout.strip() == "{'/platform/motion': 1} {'/platform/motion': 1}"
    from offline_opt.analysis.bag_io import open_reader, read_channels, typestore_from_bag

    got = read_channels(bag, "/platform/motion")
    assert got["x"].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0] and got["theta"].tolist() == [-v for v in got["x"]]
    reader = open_reader(bag)
    try:
        store = typestore_from_bag(reader)
        stamps = [(m.first_index, m.header.stamp.nanosec) for m in
                  (store.deserialize_cdr(raw, c.msgtype) for c, _t, raw in reader.messages())]
    finally:
        reader.close()
    assert stamps == [(0, 0), (4, 4 * 10**9 // 1024), (6, 6 * 10**9 // 1024)]


def test_a_closed_node_leaves_no_writer_behind(ros_env):
    """After common.close_and_shutdown, a node's transient-local history is gone from the domain, although its
    process lives on: a listener started afterwards gets nothing.  (Without the executor's shutdown the
    writer stayed, and a test rig's 2,200 step grants reached a later test's ground playback.)"""
    import sys

    listener = ("import rclpy, time; rclpy.init(); from msgs_schema.msg import Step; from et_isolation_nodes import common; "
                "n = rclpy.create_node('listener'); got = []; "
                "n.create_subscription(Step, common.STEP, lambda m: got.append(m.index), common.DATA_QOS); "
                "t = time.time()\nwhile time.time() - t < 3: rclpy.spin_once(n, timeout_sec=0.1)\nprint(got)")
    code = ("import subprocess, sys, rclpy; from rclpy.experimental import EventsExecutor; "
            "from msgs_schema.msg import Step; from et_isolation_nodes import common; common.init_ros([]); "
            "n = rclpy.create_node('writer'); pub = n.create_publisher(Step, common.STEP, common.DATA_QOS); "
            "ex = EventsExecutor(); ex.add_node(n); [pub.publish(Step(index=k)) for k in range(5)]; "
            "ex.spin_once(timeout_sec=0.1); common.close_and_shutdown([n], ex); "
            f"print(subprocess.run([sys.executable, '-c', {listener!r}], capture_output=True, text=True, "
            "timeout=60).stdout.strip())")
    res = subprocess.run([sys.executable, "-c", code], env=ros_env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"
