"""Feed a recorded bag's sensor topics into a fresh controller, in lockstep, and collect its commands.

The path a hardware-in-the-loop rig takes: the controller does not know
whether its inputs come from emulated sensors, a bag or a real driver.  In
lockstep (bag_replay waits for each command before the next sample) the
commands are those of the live run, to the last bit.

Examples
--------
From a shell::

    etiso replay bags/run --filters out/omnisens/filters.json
"""
from __future__ import annotations

import numpy as np

from . import common


def replay_into_controller(bag: str, filters: str, sensors: str, fs: float, timeout_s: float = 600.0) -> np.ndarray:
    """Commands (n, 2) [force_x, torque_y] a fresh controller computes from the bag's sensor topics."""
    import time

    from msgs_schema.msg import SampleBlock
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from .bag_replay import BagReplay
    from .controller import Controller

    topics = sorted({common.HOQI, *common.sensor_topics(sensors).values()})
    common.init_ros([])
    nodes = []
    executor = None
    try:
        replay = BagReplay({"bag": str(bag), "topics": topics, "mode": "lockstep"})
        controller = Controller({"filters": str(filters), "sensors": sensors, "fs": float(fs), "missing_after": 0})
        sink = Node("replay_sink")
        got: list = []
        sink.create_subscription(SampleBlock, common.COMMAND,
                                 lambda m: got.extend(v for _i, v in common.block_samples(m)), common.DATA_QOS)
        nodes = [replay, controller, sink]
        executor = EventsExecutor()
        for n in nodes:
            executor.add_node(n)
        deadline = time.monotonic() + timeout_s
        while not replay.finished and time.monotonic() < deadline and not common.INTERRUPT.is_set():
            executor.spin_until_future_complete(replay.done, timeout_sec=0.5)
        # The last samples are published; let the controller take them in and its commands arrive.
        from rclpy.task import Future

        idle, end = Future(), time.monotonic() + 10.0
        while time.monotonic() < end and (controller.inputs or len(got) < controller.k or replay.published == 0):
            executor.spin_until_future_complete(idle, timeout_sec=0.05)
        if not replay.finished:
            raise TimeoutError(f"{bag}: replay did not finish within {timeout_s:g} s")
        return np.array(got, float)
    finally:
        common.close_and_shutdown(nodes, executor)
