"""QoS and helpers shared by every node; topic names in :mod:`common_topics`."""
from __future__ import annotations

import os
import sys

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .common_topics import *  # noqa: F401,F403  (the topic names, re-exported)
from .common_topics import sensor_topics  # noqa: F401

#: Reliable and deep: in lockstep nothing may be dropped, and the runner bounds what is in flight.
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def make_block(msg_type, index: int, fs: float, channels, units, values, frame_id: str):
    """A SampleBlock of one sample per channel, stamped with its sim time index / fs."""
    m = msg_type()
    t_ns = (index * 1_000_000_000) // int(fs) if float(fs).is_integer() else int(round(index / fs * 1e9))
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    m.header.frame_id = frame_id
    m.first_index = index
    m.sample_rate_hz = float(fs)
    m.channels = list(channels)
    m.units = list(units)
    m.samples_per_channel = 1
    m.data = [float(v) for v in values]
    return m


def block_samples(msg):
    """[(index, (values per channel)), ...] of a SampleBlock."""
    n_ch = len(msg.channels)
    data = msg.data
    return [(msg.first_index + i, tuple(data[i * n_ch:(i + 1) * n_ch])) for i in range(msg.samples_per_channel)]


def run_node(node_factory, args=None) -> int:
    """Init rclpy, spin one node on the EventsExecutor, shut down cleanly on SIGINT; the process's exit code."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor

    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = node_factory()
        executor = EventsExecutor()
        executor.add_node(node)
        while rclpy.ok() and not getattr(node, "finished", False):
            executor.spin_once(timeout_sec=0.1)
        code = int(getattr(node, "exit_code", 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # a node that fails says why on one line and exits non-zero
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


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
