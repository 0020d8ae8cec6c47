"""controller: blending plus feedback running the exported filters, as a lifecycle node.

* configure: loads and validates ``filters`` (filters.json: finite, at this
  node's ``fs``, stable, size-capped) and builds the hot path
  (:class:`offline_opt.runtime.controller_core.ControllerCore`);
* activate: resets the filters and ramps the gain in over ``ramp_s`` (or the filters' shorter
  ``engagement.max_ramp_s``: a conditionally stable design must cross its unstable low gains quickly);
* update(): one sample, once the HoQI and both inertial channels of that
  index are in; publishes the force and torque on /controller/command.

Inputs: /sensors/hoqi (x, theta) and the configuration's inertial topics
(/sensors/omnisens, or /sensors/t360 and /sensors/brs), in instrument units
divided by ``calibration`` = [x_disp, theta_disp, x_inertial, theta_inertial].
A non-finite sample holds the last command and is counted; ``stale_limit``
bad or missing samples in a row put it in the safe state (zero output).  A
sample index that jumps, repeats or goes back is counted.  When /sim/step
grants an index ``missing_after`` samples past one still incomplete, that
sample is declared missing (realtime only; 0 in lockstep, where grants run ahead).  Status goes out on /controller/status every
``status_every`` samples.  With ``autostart`` it configures and activates
itself.  ``external_inputs``: subscribe to the sensors with volatile
durability, which matches any reliable publisher (a real sensor's driver);
inside the graph the topics are transient-local.  Each topic's first block must
be in the units the filters read (volts where filters.json has calibration filters, SI where it has
none); a block in others is dropped and the mismatch logged once.  ``anti_windup``: K's slow
sections hold their state while a command is clipped (conditional integration,
:mod:`offline_opt.runtime.controller_core`); false is the behaviour before it.
"""
from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from . import common


class Controller(LifecycleNode):
    DEFAULTS = {"filters": "", "sensors": "omnisens", "fs": 1024.0, "force_limit_n": 1000.0,
                "torque_limit_nm": 1000.0, "ramp_s": 1.0, "stale_limit": 10, "missing_after": 2,
                "calibration": [1.0, 1.0, 1.0, 1.0], "status_every": 1024, "autostart": True,
                "external_inputs": False, "anti_windup": True}

    def __init__(self, params: dict | None = None):
        super().__init__("controller", parameter_overrides=common.overrides(params))
        from msgs_schema.msg import ControllerStatus, SampleBlock, Step

        self.Block, self.Status, self.Step = SampleBlock, ControllerStatus, Step
        self.p = common.declare(self, self.DEFAULTS)
        self.fs = float(self.p["fs"])
        self.core = None
        self.input_units = None  #: the units the filter file's calibration reads (None: SI, no calibration)
        self.unit_errors = 0  #: blocks dropped for their units (said once, in the log)
        self.units_checked: set[str] = set()  #: topics whose first block's units agreed (checked once each)
        self.inputs: dict[int, dict] = {}
        self.k = 0
        self.last_index: dict[str, int] = {}
        self.index_gaps = self.duplicates = self.disordered = 0
        self.cmd_pub = common.BlockPublisher(self, SampleBlock, common.COMMAND, self.fs, ("force_x", "torque_y"),
                                             ("N", "N m"), "controller")
        self.status_pub = common.Publisher(self, ControllerStatus, common.STATUS)
        topics = common.sensor_topics(self.p["sensors"])
        self.slots = {common.HOQI: ((0, "x"), (1, "theta")),
                      topics["x"]: ((2, "x"),), topics["theta"]: ((3, "theta"),)}
        if topics["x"] == topics["theta"]:
            self.slots[topics["x"]] = ((2, "x"), (3, "theta"))
        self._picks: dict = {}  #: topic -> (its blocks' channels, (input, channel's place or None) per slot)
        qos = common.EXTERNAL_QOS if self.p["external_inputs"] else common.DATA_QOS
        for topic in self.slots:
            common.subscribe(self, SampleBlock, topic, lambda m, t=topic: self.on_sensor(t, m), qos)
        common.subscribe(self, Step, common.STEP, self.on_step)
        if self.p["autostart"]:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise RuntimeError(getattr(self, "configure_error", "configure failed"))
            self.trigger_activate()

    # -- lifecycle -------------------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        from offline_opt.runtime.controller_core import ControllerCore
        from offline_opt.runtime.filter_file import read_filter_file

        try:
            design = read_filter_file(self.p["filters"], self.fs)
            ramp_s = float(self.p["ramp_s"])
            bound = design.max_ramp_s
            if bound is not None and ramp_s > bound:
                # A conditionally stable design: a slower ramp lets disturbances grow (offline_opt.synthesis.engagement).
                self.get_logger().info(f"ramp_s {ramp_s:g} s shortened to the filters' engagement bound {bound:.3g} s")
                ramp_s = bound
            self.ramp_s = ramp_s
            self.core = ControllerCore(design.sos, self.fs, self.p["force_limit_n"], self.p["torque_limit_nm"],
                                       ramp_s, int(self.p["stale_limit"]),
                                       tuple(float(c) for c in self.p["calibration"]), design.structure,
                                       anti_windup=bool(self.p["anti_windup"]), input_sos=design.calibration)
            self.input_units = design.input_units
        except Exception as exc:
            self.configure_error = f"filters: {exc}"
            self.get_logger().error(self.configure_error)
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.core.activate()
        # one line that a rig (or a test) can wait for: the controller is in the loop from here on
        self.get_logger().info(f"active: {self.p['filters']} ({self.p['sensors']}), {self.fs:g} Hz, "
                               f"ramp {self.ramp_s:g} s")
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.core.deactivate()
        return super().on_deactivate(state)

    # -- data ------------------------------------------------------------------------------------
    def on_sensor(self, topic: str, msg) -> None:
        names = tuple(msg.channels)
        if topic not in self.units_checked and self.core is not None:
            if not self._units_agree(topic, list(names), list(msg.units)):
                return
            self.units_checked.add(topic)
        picks = self._picks.get(topic)
        if picks is None or picks[0] != names:  # where each input is in this topic's blocks, once a layout
            picks = self._picks[topic] = (names, tuple((pos, names.index(ch) if ch in names else None)
                                                       for pos, ch in self.slots[topic]))
        for i, values in common.block_samples(msg):
            last = self.last_index.get(topic, -1)
            if i == last or (i < self.k):
                self.duplicates += i == last
                self.disordered += i < last
                continue
            if i < last:
                self.disordered += 1
            elif i > last + 1:
                self.index_gaps += i - last - 1
            self.last_index[topic] = max(i, last)
            slot = self.inputs.setdefault(i, {})
            for pos, at in picks[1]:
                slot[pos] = values[at] if at is not None else float("nan")
        self.run()

    def _units_agree(self, topic: str, names, units) -> bool:
        """Whether a block's units are the ones the filters read: volts for a calibrated input, SI otherwise.
        A block in other units is dropped (its samples go missing and the controller goes safe), and said once."""
        from offline_opt.runtime.filter_file import CALIBRATED_INPUTS

        for pos, ch in self.slots[topic]:
            if ch not in names:
                continue
            got = units[names.index(ch)] if len(units) == len(names) else ""
            want = self.input_units[CALIBRATED_INPUTS[pos]] if self.input_units else ("m" if ch == "x" else "rad")
            if got != want:
                if self.unit_errors == 0:
                    self.get_logger().error(
                        f"{topic}: channel {ch} is in {got!r}, the filters read {want!r} "
                        f"({'their calibration filters' if self.input_units else 'SI, no calibration'}): "
                        f"a chain configuration and a design of another one do not belong together")
                self.unit_errors += 1
                return False
        return True

    def on_step(self, msg) -> None:
        # Realtime: a sample still incomplete this many grants later is missing (0: never, as in lockstep).
        lag = int(self.p["missing_after"])
        while self.core is not None and lag > 0 and msg.index >= self.k + lag:
            self.inputs.pop(self.k, None)
            self.publish(self.core.update(None))

    def run(self) -> None:
        while self.core is not None and len(self.inputs.get(self.k, ())) == 4:
            s = self.inputs.pop(self.k)
            self.publish(self.core.update((s[0], s[1], s[2], s[3])))

    def publish(self, command) -> None:
        k = self.k
        self.cmd_pub.publish(k, command)
        self.k += 1
        if self.k % int(self.p["status_every"]) == 0:
            self.publish_status()

    def status(self):
        c = self.core.counters
        m = self.Status()
        # The status is of the last sample done (k - 1): its index and its stamp, by the graph's one formula.
        m.index = max(self.k - 1, 0)
        m.header.stamp.sec, m.header.stamp.nanosec = common.stamp_sec_nsec(m.index, self.fs)
        m.state, m.gain = self.core.state, float(self.core.gain)
        m.nonfinite_inputs, m.missing_inputs = c.nonfinite_inputs, c.missing_inputs
        m.safe_entries, m.saturations = c.safe_entries, c.saturations
        m.index_gaps, m.duplicates, m.disordered = self.index_gaps, self.duplicates, self.disordered
        return m

    def publish_status(self) -> None:
        if self.core is not None:
            self.status_pub.publish(self.status())


def main(args=None) -> int:
    return common.run_node(Controller, args)
