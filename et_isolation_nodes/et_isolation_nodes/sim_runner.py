"""sim_runner: paces a run, in lockstep or by the wall clock, and knows when it is over.

* lockstep: /sim/step grants sample k (ground is produced up to it) only
  after the controller's command for sample k - window is in, so every node
  computes with the same inputs whatever the CPU's speed: the same seed gives
  the same payloads.  Grants never run more than ``backlog`` samples ahead of
  what the recorder has written.
* realtime: sample k is granted when it is due, at k / fs s of wall time; a
  command that is not in when the next sample is due (or never comes) is a
  missed deadline.  Cycle latency: from the time a sample was due to its
  command.  Composed with the in-process bus, a timer of the executor grants
  (the sample's whole chain then runs in that callback, in the executor's
  thread); otherwise (``--processes``, ``--no-intra-process``) a thread of its
  own paces the grants, which go out on DDS.  A graph that cannot keep up does not
  drift on with growing queues: once its last command is more than
  ``max_lag_s`` (0.5 s) behind the clock, the run stops and fails, saying so;
  so a realtime run ends within its duration plus ``max_lag_s``, whatever the
  load (plus the recorder's last flush).

The run is over when the last command is in and the recorder has written
everything.  It first waits until every topic of the graph has its
publishers and subscribers matched.
"""
from __future__ import annotations

import threading
import time

import numpy as np
from rclpy.node import Node

from . import common
from .realtime import wait_until


#: Grant times kept for the latest this many samples; far more than can be in flight (the backlog).
GRANT_RING = 1 << 16
#: In-process lockstep: grants made inside one executor callback for at most this long (see _grant_soon).
GRANT_SLICE_S = 0.02


class SimRunner(Node):
    #: realtime in-process: timer ticks a sample period (a tick finds nothing due in a few us)
    TICKS_PER_SAMPLE = 10

    def __init__(self, n_samples: int, fs: float, expected: dict, mode: str = "lockstep", window: int = 1,
                 backlog: int = 8192, stall_timeout_s: float = 30.0, match_timeout_s: float = 60.0, progress=None,
                 max_lag_s: float = 0.5, collect_garbage=None):
        super().__init__("sim_runner")
        from msgs_schema.msg import SampleBlock, Step

        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode: expected lockstep or realtime, got {mode!r}")
        self.Step = Step
        self.n, self.fs, self.mode, self.window, self.backlog = int(n_samples), float(fs), mode, int(window), backlog
        self.expected = expected
        self.stall_timeout_s, self.match_timeout_s = stall_timeout_s, match_timeout_s
        if not max_lag_s > 0:
            raise ValueError(f"max_lag_s must be > 0, got {max_lag_s}")
        self.max_lag_s = float(max_lag_s)
        self._rt_t0 = None  #: the realtime clock's start (perf_counter)
        self.step_pub = common.Publisher(self, Step, common.STEP)
        common.subscribe(self, SampleBlock, common.COMMAND, self.on_command)
        common.subscribe(self, Step, common.RECORDED, self.on_recorded)
        self.acked = -1
        self.recorded = -1
        self.granted = -1
        self.started = False
        self.finished = False
        self.exit_code = 0
        self.error = ""
        self.t_start = self.t_end = None
        self.last_progress = time.monotonic()
        self.created = time.monotonic()
        # Grant times in a ring: only the samples in flight need theirs.  The latencies keep one slot a sample
        # for the report's percentiles: 8 bytes a sample, 29 MB an hour, all of it written (NaN) here at once.
        self.grant_times = np.zeros(GRANT_RING)
        self.latency = np.full(self.n, np.nan)
        self.missed = 0
        #: the realtime thread writes granted, grant_times and missed while on_command reads them
        self._lock = threading.Lock()
        self.max_abs_command = 0.0
        from rclpy.task import Future

        self.done = Future()  #: completes when the run is over (spin_until_future_complete on it)
        self.progress = progress  #: called as progress(commands_in, n_samples) from the timer, if given
        #: called from the timer, between callbacks: the young generations' collection (realtime.QuietGC)
        self.collect_garbage = collect_garbage
        self._timer = self.create_timer(0.05, self.tick)
        # On the in-process bus a grant's whole chain (ground, plant, sensors, controller, command) runs inside
        # the call that publishes it; granting again from the command's callback all the time would make the
        # whole run one callback, and the timers (the recorder's flush, this tick) and a signal would wait for
        # its end.  So a grant is made at once while the executor's callback that began the chain has run less
        # than GRANT_SLICE_S, and otherwise at the executor's next event: a cancelled timer, reset (a few us
        # here, but now and then some ms: a slice of 20 ms makes that rare and cheap).
        self._in_process = self.step_pub.bus is not None
        #: realtime in-process: each sample's whole chain (ground to command), timed around its grant's publish
        #: (with --processes the chain spans processes and is not timed: nothing allocated for it)
        self.chain_s = np.full(self.n if mode == "realtime" and self._in_process else 0, np.nan)
        self._grant_timer = self.create_timer(1e-9, self._deferred_grant)
        self._grant_timer.cancel()
        self._slice_start = 0.0  #: when the executor callback that runs the current chain began
        self._thread = None

    # -- start-up --------------------------------------------------------------------------------
    def unmatched(self) -> list[str]:
        out = []
        for topic, (pubs, subs) in self.expected.items():
            have = (self.count_publishers(topic), self.count_subscribers(topic))
            if have[0] < pubs or have[1] < subs:
                out.append(f"{topic} ({have[0]}/{pubs} publishers, {have[1]}/{subs} subscribers)")
        return out

    def wrong_types(self) -> list[str]:
        """Our topics that some participant offers with another type than the graph's."""
        from .common_topics import TOPIC_TYPES

        out = []
        for topic, types in self.get_topic_names_and_types():
            want = TOPIC_TYPES.get(topic)
            if want is None:
                continue
            others = [t for t in types if t != want]
            if others:
                out.append(f"{topic} has type {', '.join(others)} (expected {want})")
        return out

    def tick(self) -> None:
        now = time.monotonic()
        wrong = self.wrong_types()  # before the start and all along: a participant may join late
        if wrong:
            self.fail("topic with the wrong type: " + "; ".join(wrong))
            return
        if not self.started:
            missing = self.unmatched()
            if not missing:
                self.start()
            elif now - self.created > self.match_timeout_s:
                self.fail(f"topics not matched after {self.match_timeout_s:g} s: {', '.join(missing)}")
            return
        if self.progress is not None:
            self.progress(self.acked + 1, self.n)
        if self.collect_garbage is not None:
            self.collect_garbage()
        if self.acked >= self.n - 1 and self.recorded >= self.n - 1:
            self.finish()
        elif (self.mode == "realtime" and self._rt_t0 is not None and self.acked < self.n - 1
              and time.perf_counter() - self._rt_t0 > (self.n - 1) / self.fs + self.max_lag_s):
            # every grant is out and the last commands are still not in: as far behind as the loop allows
            lag_s = time.perf_counter() - (self._rt_t0 + (self.acked + 1) / self.fs)  # since the next one was due
            self.fail(self._behind_message(self.n, int(lag_s * self.fs)))
        elif now - self.last_progress > self.stall_timeout_s:
            self.fail(f"no progress for {self.stall_timeout_s:g} s: last command {self.acked}, "
                      f"last recorded {self.recorded} of {self.n} samples")

    def start(self) -> None:
        self.started = True
        self.t_start = time.perf_counter()
        self.last_progress = time.monotonic()
        if self.mode == "lockstep":
            self._slice_start = time.perf_counter()
            self.grant()
        elif self._in_process:
            self._rt_t0 = time.perf_counter()
            # ten ticks a sample (a tick finds nothing due in a few us): a sample is granted at most a tenth of
            # a period after it is due; the callback grants everything due, however late it runs
            self._rt_timer = self.create_timer(1.0 / (self.TICKS_PER_SAMPLE * self.fs), self._realtime_tick)
        else:
            self._thread = threading.Thread(target=self.realtime_loop, daemon=True)
            self._thread.start()

    # -- pacing ----------------------------------------------------------------------------------
    def publish_step(self, k: int, due: float | None = None) -> None:
        m = self.Step()
        m.header.stamp.sec, m.header.stamp.nanosec = common.stamp_sec_nsec(k, self.fs)
        m.index = k
        m.node = "sim_runner"
        with self._lock:
            self.grant_times[k % GRANT_RING] = time.perf_counter() if due is None else due
        self.step_pub.publish(m)

    def grant(self) -> None:
        # With a window of W, grants go out W/2 samples at a time, one step message each, so that the ground
        # comes in blocks; with W = 1 this is the strict one-sample handshake.  Always the same quanta, however
        # late the call: the ground's blocks (and so the bag) do not depend on when the grant is made.
        limit = min(self.acked + self.window, self.recorded + self.backlog, self.n - 1)
        quantum = max(1, self.window // 2)
        while limit - self.granted >= quantum:
            self.granted += quantum
            self.publish_step(self.granted)
        if limit == self.n - 1 and limit > self.granted:
            self.granted = limit
            self.publish_step(limit)

    def realtime_loop(self) -> None:
        period = 1.0 / self.fs
        t0 = self._rt_t0 = time.perf_counter()
        lag_samples = int(np.ceil(self.max_lag_s * self.fs))
        for k in range(self.n):
            due = t0 + k * period
            wait_until(due)
            if self.finished:  # checked before publishing: the node may be on its way to destroy_node
                return
            with self._lock:
                behind = k - 1 - self.acked
                self.granted = k
            if behind > lag_samples:
                self.fail(self._behind_message(k, behind))
                return
            self.publish_step(k, due)

    def _realtime_tick(self) -> None:
        if self.finished:
            self._rt_timer.cancel()
            return
        now = time.perf_counter()
        due_k = min(int((now - self._rt_t0) * self.fs), self.n - 1)
        while self.granted < due_k and not self.finished:
            k = self.granted + 1
            # The chain runs in this callback, so no command is ever outstanding here: a graph that cannot
            # keep up shows as samples granted late, and the lag is the time since sample k was due.
            lag_s = time.perf_counter() - (self._rt_t0 + k / self.fs)
            if lag_s > self.max_lag_s:
                self.fail(self._behind_message(k, int(lag_s * self.fs)))
                return
            self.granted = k
            t_chain = time.perf_counter()
            self.publish_step(k, self._rt_t0 + k / self.fs)  # the chain runs in this call
            self.chain_s[k] = time.perf_counter() - t_chain
        if self.granted >= self.n - 1:
            self._rt_timer.cancel()

    def on_command(self, msg) -> None:
        now = time.perf_counter()
        with self._lock:
            for i, values in common.block_samples(msg):
                self.acked = max(self.acked, i)
                if 0 <= i < self.n and self.granted - i < GRANT_RING:
                    self.latency[i] = now - self.grant_times[i % GRANT_RING]
                if self._rt_t0 is not None and now > self._rt_t0 + (i + 1) / self.fs:
                    self.missed += 1  # in after the next sample was due
                self.max_abs_command = max(self.max_abs_command, max(abs(v) for v in values))
        self.last_progress = time.monotonic()
        if self.mode == "lockstep":
            self._grant_soon()

    def _grant_soon(self) -> None:
        if not self._in_process or time.perf_counter() - self._slice_start < GRANT_SLICE_S:
            self.grant()  # on the bus: delivered once the message being delivered is done (breadth-first)
        elif self._grant_timer.is_canceled():
            self._grant_timer.reset()

    def _deferred_grant(self) -> None:
        self._grant_timer.cancel()
        self._slice_start = time.perf_counter()
        self.grant()

    def on_recorded(self, msg) -> None:
        if msg.node == "recorder":
            self.recorded = max(self.recorded, msg.index)
            self.last_progress = time.monotonic()
            if self.mode == "lockstep":
                self._grant_soon()

    # -- the end ---------------------------------------------------------------------------------
    def destroy_node(self):
        """Stop and join the pacing thread first: it publishes through this node's publisher."""
        self.finish()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)  # at most a period and one publish
        return super().destroy_node()

    def finish(self) -> None:
        if not self.finished:
            self.t_end = time.perf_counter()
            self.finished = True
            self.done.set_result(True)

    def _behind_message(self, k: int, behind: int) -> str:
        return (f"realtime: the graph fell {behind / self.fs:.2f} s behind the clock at sample {k} of {self.n} "
                f"(more than max_lag_s = {self.max_lag_s:g} s): it cannot keep up at {self.fs:g} Hz on this "
                f"machine; stopped after {self.acked + 1} commands, {self.missed} deadlines missed")

    def fail(self, why: str) -> None:
        self.error = why
        self.exit_code = 1
        self.get_logger().error(why)
        self.finish()

    def report(self) -> dict:
        wall = (self.t_end or time.perf_counter()) - (self.t_start or time.perf_counter())
        lat = self.latency[np.isfinite(self.latency)]
        sim_s = (self.acked + 1) / self.fs  # what was run: all of it, unless the run was stopped early
        out = {"mode": self.mode, "samples": self.n, "fs_hz": self.fs, "sim_s": sim_s, "wall_s": wall,
               "speed_sim_per_wall": sim_s / wall if wall > 0 else float("nan"),
               "commands": self.acked + 1, "max_abs_command": self.max_abs_command, "error": self.error}
        if self.mode == "realtime":
            out.update(missed_deadlines=self.missed + max(self.granted - self.acked, 0),  # + granted, never in
                       latency_ms={"median": float(np.median(lat) * 1e3) if lat.size else None,
                                   "p99": float(np.percentile(lat, 99) * 1e3) if lat.size else None,
                                   "p99.9": float(np.percentile(lat, 99.9) * 1e3) if lat.size else None,
                                   "max": float(np.max(lat) * 1e3) if lat.size else None})
            chain = self.chain_s[np.isfinite(self.chain_s)]
            if chain.size:  # composed: the chain runs inside the grant (with --processes it spans processes)
                out["chain_ms"] = {"median": float(np.median(chain) * 1e3),
                                   "p99": float(np.percentile(chain, 99) * 1e3), "max": float(chain.max() * 1e3)}
        return out
