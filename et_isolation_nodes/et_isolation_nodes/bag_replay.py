"""bag_replay: publish a recorded bag's topics again.

* ``mode: timed`` (default): with their recorded timing (log-time gaps,
  divided by ``rate``), as a rig's recorded session would arrive;
* ``mode: lockstep``: sample by sample, each index published only once the
  controller's /controller/command for the previous index is in, so a fresh
  controller fed the recorded sensors computes exactly what it computed live.

``topics``: which topics to publish (default: the sensor topics).  The bag
is streamed, never loaded whole.  ``finished`` is set at the end of the bag.
"""
from __future__ import annotations

import time

from rclpy.node import Node

from offline_opt.runtime import cdr

from . import common


class BagReplay(Node):
    DEFAULTS = {"bag": "", "topics": [common.HOQI, common.OMNISENS, common.T360, common.BRS], "mode": "timed",
                "rate": 1.0}

    def __init__(self, params: dict | None = None):
        super().__init__("bag_replay", parameter_overrides=common.overrides(params))
        import msgs_schema.msg as schema

        from offline_opt.analysis.bag_io import open_reader

        p = common.declare(self, self.DEFAULTS)
        if p["mode"] not in ("timed", "lockstep"):
            raise ValueError(f"mode: expected timed or lockstep, got {p['mode']!r}")
        if not p["rate"] > 0:
            raise ValueError(f"rate: must be > 0, got {p['rate']}")
        self.mode, self.rate = p["mode"], float(p["rate"])
        self.reader = open_reader(p["bag"])
        conns = [c for c in self.reader.connections if c.topic in p["topics"]]
        if not conns:
            raise ValueError(f"{p['bag']}: none of the topics {list(p['topics'])} is in the bag")
        self.topics = sorted({c.topic for c in conns})
        self.pubs = {}
        for c in conns:
            type_name = c.msgtype.rsplit("/", 1)[-1]
            self.pubs[c.topic] = self.create_publisher(getattr(schema, type_name), c.topic, common.DATA_QOS)
        self.messages = self.reader.messages(connections=conns)
        from rclpy.task import Future

        self.pending = None
        self.finished = False
        self.done = Future()  #: completes at the end of the bag
        self.published = 0
        self.acked = -1
        self.t0_wall = None
        self.t0_log = None
        if self.mode == "lockstep":
            self.create_subscription(schema.SampleBlock, common.COMMAND, self.on_command, common.DATA_QOS)
        self.create_timer(0.001, self.pump)

    def expected(self) -> dict:
        """topic -> (publishers, subscribers) this node needs matched before it starts."""
        return {t: (1, 1) for t in self.topics}

    def _next(self):
        if self.pending is None:
            self.pending = next(self.messages, None)
            if self.pending is None and not self.finished:
                self.finished = True
                self.done.set_result(True)
        return self.pending

    def _publish(self, item) -> None:
        conn, _t, raw = item
        self.pubs[conn.topic].publish(raw)
        self.published += 1
        self.pending = None

    def pump(self) -> None:
        if any(pub.get_subscription_count() == 0 for pub in self.pubs.values()) and self.published == 0:
            return  # wait for the subscribers before the first message
        if self.mode == "timed":
            now = time.monotonic()
            while (item := self._next()) is not None:
                if self.t0_wall is None:
                    self.t0_wall, self.t0_log = now, item[1]
                if (item[1] - self.t0_log) * 1e-9 / self.rate > now - self.t0_wall:
                    return
                self._publish(item)
        else:
            self.release()

    def on_command(self, msg) -> None:
        self.acked = max(self.acked, msg.first_index + msg.samples_per_channel - 1)
        self.release()

    def release(self) -> None:
        # Publish every message of the next sample index (one per topic), then wait for its command.
        while (item := self._next()) is not None:
            index = cdr.block_extent(item[2])[0]
            if index > self.acked + 1:
                return
            self._publish(item)

    def close(self) -> None:
        self.reader.close()


def main(args=None) -> int:
    return common.run_node(BagReplay, args)
