"""intra_process: hand a message to the subscribers in this process directly, as rclcpp's intra-process communication does.

rclpy has no intra-process path: in a composed run every sample went
through DDS and back (serialise, loopback, deserialise into a new message
object: most of a lockstep step's cost).  With a :class:`Bus` installed
(:func:`installed`), :func:`subscribe` registers a callback on the bus for the
topics it carries, and :class:`BlockPublisher` / :class:`Publisher` call those
callbacks with the message object itself.  They publish on DDS as well only
while a subscriber outside the process is matched (``get_subscription_count``,
asked at most every 10 ms: the in-process subscribers have no DDS
subscription; :class:`~.common.OutsideSubscribers`), so an outside listener
sees every message from at most 10 ms after it is matched, and every message
of a run that awaits it (``--await-subscriber``).

Delivery is breadth-first through one queue: a callback that publishes (the
plant's output, which the sensors turn into the controller's inputs, whose
command advances the plant) does not re-enter another callback half-way;
messages are delivered in the order they were published, every callback of
one message before the next message.  A block's message object comes back to
its publisher's pool once every callback has had it (no callback keeps it:
they copy what they need), so the hot path allocates no message.

Raw subscribers (the recorder) get the message's serialised bytes with zero
padding (:mod:`offline_opt.runtime.cdr`), the same bytes as a DDS message once its padding is
zeroed: a lockstep bag is the same with and without the bus.  They are called
once every other callback of the chain has run, in the order the messages were
published (the bytes are made at once, so the pooled block goes back as
before): the recorder's work (a third of a realtime sample's chain) comes after
the command, off its path.

Callbacks run in the thread that publishes: every publisher on the bus must
publish from the executor's thread (the realtime runner's clock thread
publishes /sim/step, which therefore stays on DDS).

Examples
--------
>>> bus = Bus({"/a"})
>>> got = []
>>> bus.subscribe("/a", got.append)
>>> bus.publish("/a", "hello", raw_of=None)
>>> got
['hello']
"""
from __future__ import annotations

import collections
import contextlib

_current: list["Bus"] = []


def current() -> "Bus | None":
    """The bus of the composed run being built, or None (pure DDS)."""
    return _current[-1] if _current else None


@contextlib.contextmanager
def installed(bus: "Bus | None"):
    """Nodes built inside this block use ``bus`` for the topics it carries (None: pure DDS)."""
    if bus is None:
        yield None
        return
    _current.append(bus)
    try:
        yield bus
    finally:
        _current.remove(bus)


class Bus:
    """In-process delivery of the ``topics`` it carries: callbacks called with the message, breadth-first."""

    def __init__(self, topics):
        self.topics = frozenset(topics)
        self._subscribers: dict[str, list] = {t: [] for t in self.topics}
        self._queue: collections.deque = collections.deque()
        self._deferred: collections.deque = collections.deque()  #: (raw callback, bytes), after the chain
        self._draining = False
        self.delivered = 0  #: messages delivered (each once, to every in-process subscriber of its topic)

    def carries(self, topic: str) -> bool:
        return topic in self.topics

    def subscribe(self, topic: str, callback, raw: bool = False) -> None:
        """Call ``callback(msg)`` (``raw``: with the serialised bytes) for every message published on ``topic``."""
        if topic not in self.topics:
            raise ValueError(f"{topic}: not a topic of this in-process bus")
        self._subscribers[topic].append((callback, raw))

    def subscribers(self, topic: str) -> int:
        return len(self._subscribers.get(topic, ()))

    def publish(self, topic: str, msg, raw_of, release=None) -> None:
        """Deliver ``msg`` to the subscribers of ``topic``; ``raw_of(msg)`` serialises it for raw ones.

        ``release(msg)`` is called once every subscriber has had it.  Called
        from a callback, the message waits in the queue until that callback
        returns.
        """
        self._queue.append((topic, msg, raw_of, release))
        if self._draining:
            return
        self._draining = True
        queue, deferred = self._queue, self._deferred
        try:
            while queue or deferred:
                if not queue:  # the chain is done (its command out): now the raw subscribers, in publish order
                    callback, raw = deferred.popleft()
                    callback(raw)
                    continue
                topic, msg, raw_of, release = queue.popleft()
                raw = None
                for callback, wants_raw in self._subscribers[topic]:
                    if wants_raw:
                        if raw is None:
                            raw = raw_of(msg)
                        deferred.append((callback, raw))
                    else:
                        callback(msg)
                self.delivered += 1
                if release is not None:
                    release(msg)
        except BaseException:
            queue.clear()  # the run is failing: what is queued would be delivered into a graph in an unknown state
            deferred.clear()
            raise
        finally:
            self._draining = False


class LocalBlock:
    """A SampleBlock as the in-process subscribers read it (the fields they use), reused through a pool."""

    __slots__ = ("first_index", "samples_per_channel", "sample_rate_hz", "channels", "units", "data", "stamp_ns",
                 "frame_id")

    def __init__(self, channels, units, sample_rate_hz: float, frame_id: str):
        self.channels, self.units = tuple(channels), tuple(units)
        self.sample_rate_hz, self.frame_id = float(sample_rate_hz), frame_id
        self.first_index = self.samples_per_channel = self.stamp_ns = 0
        self.data: list = []
