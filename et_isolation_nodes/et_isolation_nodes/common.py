"""QoS and helpers shared by every node; topic names in :mod:`common_topics`."""
from __future__ import annotations

import os
import signal
import sys
import threading
import time

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .common_topics import *  # noqa: F401,F403  (the topic names, re-exported)
from .common_topics import sensor_topics  # noqa: F401
from offline_opt.runtime.cdr import stamp_of, stamp_sec_nsec  # noqa: F401  (the graph's one sample-time formula, re-exported)

#: Reliable and deep: in lockstep nothing may be dropped, and the runner bounds what is in flight.
#: Transient local: a subscriber whose match with a publisher completes a moment after the first
#: message still gets it (graph-level discovery, which the runner waits for, is not per-pair matching).
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: For inputs from outside the graph (a real sensor's driver): volatile matches any publisher.
EXTERNAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)


def make_block(msg_type, index: int, fs: float, channels, units, values, frame_id: str):
    """A SampleBlock of one sample per channel, stamped with its sim time index / fs."""
    m = msg_type()
    m.header.frame_id = frame_id
    m.sample_rate_hz = float(fs)
    m.channels = list(channels)
    m.units = list(units)
    return fill_block(m, index, fs, values, 1)


def fill_block(m, index: int, fs: float, values, n: int = 1):
    """Set the index, stamp and samples of a reused SampleBlock (publishing serialises at once, so reuse is safe).

    Filling one message per publisher instead of building a new one is about a
    tenth of a lockstep step's cost.
    """
    m.header.stamp.sec, m.header.stamp.nanosec = stamp_sec_nsec(index, fs)
    m.first_index = index
    m.samples_per_channel = n
    m.data = [float(v) for v in values]
    return m


class OutsideSubscribers:
    """Whether a DDS subscriber outside the process is matched to ``pub`` (in-process subscribers have no DDS
    subscription), asked of DDS at most every ``every_s`` seconds: the question cost 2 us, four times a sample
    of a composed lockstep run.  The first call asks, so a subscriber that a run awaits before its first
    sample gets every message; one matched during a run gets them from at most ``every_s`` after.
    """

    __slots__ = ("pub", "every_s", "_matched", "_asked")

    def __init__(self, pub, every_s: float = 0.01):
        self.pub, self.every_s = pub, every_s
        self._matched, self._asked = False, -float("inf")

    def __call__(self) -> bool:
        now = time.perf_counter()
        if now - self._asked >= self.every_s:
            self._matched, self._asked = self.pub.get_subscription_count() > 0, now
        return self._matched


class BlockPublisher:
    """A publisher of SampleBlocks with fixed channels and units, one reused message.

    In a composed run with an in-process bus (:mod:`intra_process`) that
    carries ``topic``, the block goes to the in-process subscribers directly,
    in a pooled :class:`~.intra_process.LocalBlock`, and on DDS only while a
    subscriber outside the process is matched.
    """

    def __init__(self, node, msg_type, topic: str, fs: float, channels, units, frame_id: str):
        from offline_opt.runtime import cdr

        from . import intra_process

        self.pub = node.create_publisher(msg_type, topic, DATA_QOS)
        self.topic = topic
        self.fs = float(fs)
        self.msg = make_block(msg_type, 0, fs, channels, units, [0.0] * len(channels), frame_id)
        bus = intra_process.current()
        self.bus = bus if bus is not None and bus.carries(topic) else None
        if self.bus is not None:
            self._outside = OutsideSubscribers(self.pub)
            self._encoder = cdr.BlockEncoder(frame_id, channels, units, self.fs)
            self._pool: list = []
            self._new_block = lambda: intra_process.LocalBlock(channels, units, self.fs, frame_id)
            self._stamp_of = cdr.stamp_of

    def publish(self, index: int, values, n: int = 1) -> None:
        bus = self.bus
        if bus is None or self._outside():
            self.pub.publish(fill_block(self.msg, index, self.fs, values, n))
        if bus is None:
            return
        block = self._pool.pop() if self._pool else self._new_block()
        block.first_index, block.samples_per_channel = index, n
        block.stamp_ns = self._stamp_of(index, self.fs)
        block.data[:] = map(float, values)
        bus.publish(self.topic, block, self._encode, self._pool.append)

    def _encode(self, block) -> bytes:
        return self._encoder.encode(block.first_index, block.stamp_ns, block.samples_per_channel, block.data)


class Publisher:
    """A publisher of any message type that uses the in-process bus for the topics it carries (see BlockPublisher)."""

    def __init__(self, node, msg_type, topic: str, qos=DATA_QOS):
        from . import intra_process

        self.pub = node.create_publisher(msg_type, topic, qos)
        self.topic = topic
        bus = intra_process.current()
        self.bus = bus if bus is not None and bus.carries(topic) else None
        self._outside = OutsideSubscribers(self.pub)

    def publish(self, msg) -> None:
        if self.bus is None or self._outside():
            self.pub.publish(msg)
        if self.bus is not None:
            from rclpy.serialization import serialize_message

            self.bus.publish(self.topic, msg, serialize_message)


def subscribe(node, msg_type, topic: str, callback, qos=DATA_QOS, raw: bool = False):
    """node.create_subscription, or, for a topic that this process's in-process bus carries, a bus subscription."""
    from . import intra_process

    bus = intra_process.current()
    if bus is not None and bus.carries(topic):
        bus.subscribe(topic, callback, raw)
        return None
    return node.create_subscription(msg_type, topic, callback, qos, raw=raw)


def block_samples(msg):
    """[(index, (values per channel)), ...] of a SampleBlock."""
    data = msg.data
    n = msg.samples_per_channel
    if n == 1 and len(data) == len(msg.channels):  # the loop's messages: one sample each, six a sample of a run
        return [(msg.first_index, tuple(data))]
    n_ch = len(msg.channels)
    return [(msg.first_index + i, tuple(data[i * n_ch:(i + 1) * n_ch])) for i in range(n)]


#: Set by SIGINT or SIGTERM once :func:`init_ros` has run; holds the signal's number.
INTERRUPT = threading.Event()
_interrupt_signal: list[int] = []
_previous_handlers: dict[int, object] = {}


_spinning: list = []  #: the futures spin_until is waiting on; a signal completes them


def _on_signal(signum, _frame) -> None:
    _interrupt_signal.append(signum)
    INTERRUPT.set()
    for stop in list(_spinning):
        if not stop.done():
            stop.set_result(None)


def init_ros(args=None) -> None:
    """rclpy.init, with SIGINT and SIGTERM setting :data:`INTERRUPT` instead of raising.

    rclpy's own handler lets Python raise KeyboardInterrupt wherever the main
    thread is, which can be half-way through the recorder writing an MCAP
    record: the bag is then closed around a torn record (seen in CI).  A flag
    that :func:`spin_until` checks between callbacks stops the run at a clean
    point instead, and SIGTERM closes the bag as SIGINT does.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    INTERRUPT.clear()
    _interrupt_signal.clear()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            _previous_handlers.setdefault(sig, signal.signal(sig, _on_signal))


def interrupted() -> str | None:
    """The name of the signal that stopped the run ("SIGINT", "SIGTERM"), or None."""
    return signal.Signals(_interrupt_signal[0]).name if INTERRUPT.is_set() and _interrupt_signal else None


def spin_until(executor, future) -> None:
    """Spin until ``future`` is done, rclpy is shut down or a signal came (:func:`init_ros`).

    rclpy 7.1's EventsExecutor.spin_until_future_complete without a timeout
    (and its spin()) never runs a callback, and with one it does not return
    while callbacks keep coming (both seen here).  So it spins in slices on a
    future of its own that ``future`` and the signal handler both complete.
    """
    import rclpy
    from rclpy.task import Future

    stop = Future()

    def release(_done=None):
        if not stop.done():
            stop.set_result(None)

    future.add_done_callback(release)
    _spinning.append(stop)
    try:
        while not future.done() and rclpy.ok() and not INTERRUPT.is_set():
            executor.spin_until_future_complete(stop, timeout_sec=0.2)
    finally:
        _spinning.remove(stop)


def run_node(node_factory, args=None) -> int:
    """Init rclpy, spin one node on the EventsExecutor, shut down cleanly on SIGINT; the process's exit code."""
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor

    init_ros(args)
    node = executor = None
    code = 0
    try:
        from .realtime import QuietGC, scheduling_from_env

        node = node_factory()
        # the launcher's --rt-priority / --cpus (the controller's process): after the node's DDS threads,
        # before the executor's (see sim._run_composed)
        scheduling_from_env()
        executor = EventsExecutor()
        executor.add_node(node)
        from rclpy.task import Future

        quiet = QuietGC()
        node.create_timer(0.1, quiet.collect)  # the young generations, between callbacks
        # EventsExecutor.spin() has the same flaw as an untimed spin_until_future_complete: spin in slices.
        with quiet:
            spin_until(executor, getattr(node, "done", None) or Future())
        code = int(getattr(node, "exit_code", 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # a node that fails says why on one line and exits non-zero
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        code = 1
    finally:
        close_and_shutdown([node] if node is not None else [], executor)
    return code


def close_and_shutdown(nodes, executor=None) -> None:
    """Close every node that holds a resource (the recorder's bag, a replay's reader), destroy it, shut rclpy down.

    The executor is shut down first: an EventsExecutor that still holds a node
    keeps its DDS writers alive after destroy_node and rclpy.shutdown, and a
    transient-local writer then hands its history to any later subscriber of
    the same domain in this process's lifetime (seen: a test rig's 2,200 step
    grants drove a later run's ground playback past its end).  The signal
    handlers from before :func:`init_ros` come back afterwards (a second Ctrl-C
    then stops a process stuck after the graph).
    """
    import rclpy

    if executor is not None:
        executor.shutdown()
    for node in nodes:
        close = getattr(node, "close", None)
        if close is not None:
            close()
        node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()
    if threading.current_thread() is threading.main_thread():
        for sig, handler in _previous_handlers.items():
            signal.signal(sig, handler)
        _previous_handlers.clear()


def localhost_env(domain_id: int | None = None) -> dict[str, str]:
    """Environment for a run that stays on this machine (and, with domain_id, away from other runs)."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


def overrides(values: dict | None):
    """Parameter overrides for a node built in-process (the composed graph)."""
    from rclpy.parameter import Parameter

    return [Parameter(k, value=v) for k, v in (values or {}).items()]


def declare(node, defaults: dict) -> dict:
    """Declare each parameter with its typed default; return the values in force."""
    return {k: node.declare_parameter(k, v).value for k, v in defaults.items()}
