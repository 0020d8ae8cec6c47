"""recorder: every topic of the run into a rosbag2 bag (MCAP storage plus metadata.yaml), with rosbags.

Messages are taken serialised (raw CDR, as rclpy received them) and written
with their header stamp as the log time, so a lockstep run's messages are the
same bytes for the same seed (the chunking follows the wall clock).  Every
``flush_s`` seconds (and at every 1 MiB) the pending chunk is closed and
written out: a chunk on disk is what survives a crash, so a killed recorder
loses at most the last ``flush_s`` of wall time (``etiso bag repair`` rebuilds
the rest).  metadata.yaml is written only when the bag is closed (at the end,
or on SIGINT/SIGTERM), so a bag cut short by a crash never looks whole.
``bag`` must not exist yet.  ``run_info`` (JSON: config, filters, fs, seed,
mode) goes into metadata.yaml's custom_data for the analysis.  /sim/recorded
reports how far every SampleBlock topic is written (every 256 samples, at
every flush, and at once for the last of ``samples``), so the runner can wait
for the record.  Blocks are written with their alignment padding zeroed
(:mod:`offline_opt.runtime.cdr`: Fast-CDR leaves it uninitialised), so a lockstep run's bag
holds the same bytes for the same seed, over DDS or in-process.

A SampleBlock whose samples are already written is dropped and counted
(``duplicates``): with transient-local durability, a reader whose match with a
writer is re-established (seen with one process per node on a loaded CI
machine) gets the writer's history again, and a bag must hold each sample
once.  A block that only partly overlaps what is written keeps its new samples
(written as a block of those alone, counted in ``trimmed``).  A gap is written
as it comes: the analysis names it.
"""
from __future__ import annotations

import struct
from array import array
from collections import defaultdict
from io import BytesIO
from itertools import chain
from pathlib import Path

from rclpy.node import Node

from . import common
from offline_opt.runtime.cdr import BlockCanonicaliser

TOPIC_TYPES = {t: full.rsplit("/", 1)[-1] for t, full in common.TOPIC_TYPES.items() if t != common.RECORDED}


class Recorder(Node):
    DEFAULTS = {"bag": "", "topics": [common.GROUND, common.PLATFORM, common.HOQI, common.OMNISENS,
                                      common.COMMAND, common.STATUS], "flush_s": 0.5,
                "run_info": "", "samples": 0}

    def __init__(self, params: dict | None = None):
        super().__init__("recorder", parameter_overrides=common.overrides(params))
        import msgs_schema.msg as schema
        from rosbags.rosbag2 import StoragePlugin, Writer

        from offline_opt.analysis.bag_io import typestore_with_schema

        p = common.declare(self, self.DEFAULTS)
        if not p["bag"]:
            raise ValueError("parameter 'bag' is empty")
        path = Path(p["bag"])
        if path.exists():
            raise FileExistsError(f"{path}: the bag already exists (not overwriting)")
        unknown = [t for t in p["topics"] if t not in TOPIC_TYPES]
        if unknown:
            raise ValueError(f"topics: no known type for {unknown}")
        store = typestore_with_schema()
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        if p["run_info"]:  # what produced the bag (config, filters, fs, seed, mode), for the analysis
            self.writer.set_custom_data("et_isolation.run", p["run_info"])
        self.writer.open()
        self.path = path
        self.samples = int(p["samples"])  #: samples the run will have (0: not known)
        self.connections = {}
        self.store = store
        #: topic -> its blocks with zeroed padding (Fast-CDR leaves padding uninitialised: see cdr)
        self.canonical: dict[str, BlockCanonicaliser] = {}
        self.counts: dict[str, int] = {}  #: topic -> samples written (SampleBlock topics)
        self.duplicates: dict[str, int] = {}  #: topic -> re-delivered blocks dropped
        self.trimmed: dict[str, int] = {}  #: topic -> partly re-delivered blocks, written from their first new sample
        for topic in p["topics"]:
            type_name = TOPIC_TYPES[topic]
            conn = self.writer.add_connection(topic, f"msgs_schema/msg/{type_name}", typestore=store)
            self.connections[topic] = conn
            sub = common.subscribe(self, getattr(schema, type_name), topic,
                                   lambda raw, t=topic: self.on_message(t, raw), raw=True)
            if type_name == "SampleBlock":
                self.counts[topic] = 0
                # in-process (sub is None), the bytes come from cdr.BlockEncoder: their padding is zero already
                self.canonical[topic] = BlockCanonicaliser(zeroed=sub is None)
        adopt_chunk(self.writer.storage)  # after the connections: their records are in the first chunk
        self.recorded_pub = common.Publisher(self, schema.Step, common.RECORDED)
        from rclpy.serialization import serialize_message

        for topic, type_name in ((t, TOPIC_TYPES[t]) for t in p["topics"] if t not in self.canonical):
            # rosbags builds its (de)serialisers on first use: 12 ms at the controller's first status, a
            # realtime run's deadline missed ten times over.  Built here, at configure time.
            full = f"msgs_schema/msg/{type_name}"
            store.serialize_cdr(store.deserialize_cdr(serialize_message(getattr(schema, type_name)()), full), full)
        self.Step = schema.Step
        self.create_timer(float(p["flush_s"]), self.flush)
        self._reported = -1

    def on_message(self, topic: str, raw: bytes) -> None:
        canonical = self.canonical.get(topic)
        if canonical is not None:
            raw, first, n = canonical(raw)
            written = self.counts[topic]
            if written and first < written:
                if first + n <= written:
                    self.duplicates[topic] = self.duplicates.get(topic, 0) + 1
                    return
                raw, first, n = self._new_samples_only(raw, written), written, first + n - written
                self.trimmed[topic] = self.trimmed.get(topic, 0) + 1
        else:  # a rare message (the controller's status): rosbags' serialiser writes zero padding
            type_name = f"msgs_schema/msg/{TOPIC_TYPES[topic]}"
            raw = self.store.serialize_cdr(self.store.deserialize_cdr(raw, type_name), type_name)
        sec = int.from_bytes(raw[4:8], "little", signed=True)
        nsec = int.from_bytes(raw[8:12], "little")
        append_message(self.writer, self.connections[topic], sec * 1_000_000_000 + nsec, raw)
        if canonical is not None:
            written = self.counts[topic] = first + n  # samples written so far on this topic
            # what every topic has written is at most this topic's: the minimum only when that may report
            if written - 1 >= self._reported + 256 or written >= self.samples > 0:
                done = min(self.counts.values()) - 1
                if done >= self._reported + 256 or (done == self.samples - 1 and done > self._reported):
                    self.report(done)  # the last sample at once: the runner waits for it to end the run

    def _new_samples_only(self, raw: bytes, written: int) -> bytes:
        """The block from sample ``written`` on: index, stamp, count and data cut; serialised by rosbags (zero
        padding).  Rare (a re-delivered history that straddles what is written), so not the fast path."""
        import dataclasses

        from offline_opt.runtime.cdr import stamp_sec_nsec

        full = "msgs_schema/msg/SampleBlock"
        m = self.store.deserialize_cdr(bytes(raw), full)
        skip, width = written - m.first_index, len(m.channels)
        sec, nsec = stamp_sec_nsec(written, m.sample_rate_hz)
        header = dataclasses.replace(m.header, stamp=dataclasses.replace(m.header.stamp, sec=sec, nanosec=nsec))
        m = dataclasses.replace(m, header=header, first_index=written, samples_per_channel=m.samples_per_channel - skip,
                                data=m.data[skip * width:])
        return self.store.serialize_cdr(m, full)

    def report(self, done: int) -> None:
        m = self.Step()
        m.index = max(done, 0)
        m.node = "recorder" if done >= 0 else "recorder:empty"
        self.recorded_pub.publish(m)
        self._reported = done

    def flush(self) -> None:
        storage = self.writer.storage
        if storage is not None:
            if storage.chunk.bio.tell():
                close_chunk(storage)  # rosbags' MCAP writer keeps the chunk in memory until 1 MiB
            storage.bio.flush()
        if self.counts:
            self.report(min(self.counts.values()) - 1)

    def close(self) -> None:
        """Write the summary, the index and metadata.yaml: the bag becomes whole."""
        if self.duplicates:
            self.get_logger().warning("re-delivered blocks dropped (each sample is in the bag once): "
                                      + ", ".join(f"{t} {n}" for t, n in sorted(self.duplicates.items())))
        if self.trimmed:
            self.get_logger().warning("partly re-delivered blocks written from their first new sample: "
                                      + ", ".join(f"{t} {n}" for t, n in sorted(self.trimmed.items())))
        if self.writer.storage is not None:
            finish_bag(self.writer)


_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # MCAP Message record: opcode, length, channel, sequence, log and publish time


def append_message(writer, connection, timestamp: int, data: bytes) -> None:
    """What ``rosbags.rosbag2.Writer.write`` does for an MCAP bag without compression, in one pack.

    rosbags 0.11.9 (pinned) spends about 14 us a message on checks and six
    small writes; a recorder of a lockstep run writes four or five messages a
    sample.  The same bookkeeping (counts, statistics, the chunk's index) and
    the same bytes: ``tests/nodes/test_intra_process.py`` compares both
    writers' files.
    """
    storage = writer.storage
    cid = connection.id
    # comparisons, not min() and max(): twelve builtin calls a sample of a lockstep run
    if timestamp < storage.message_start_time:
        storage.message_start_time = timestamp
    if timestamp > storage.message_end_time:
        storage.message_end_time = timestamp
    storage.channel_stats[cid] += 1
    chunk = storage.chunk
    if timestamp < chunk.message_start_time:
        chunk.message_start_time = timestamp
    if timestamp > chunk.message_end_time:
        chunk.message_end_time = timestamp
    bio = chunk.bio
    chunk.msgs[cid].extend((timestamp, bio.tell()))  # flat (log time, offset) pairs: see adopt_chunk
    bio.write(_MESSAGE_HEAD.pack(0x05, 22 + len(data), cid, 0, timestamp, timestamp))
    bio.write(data)
    writer.counts[cid] += 1
    if timestamp < writer.min_timestamp:
        writer.min_timestamp = timestamp
    if timestamp > writer.max_timestamp:
        writer.max_timestamp = timestamp
    if bio.tell() > 2**20:
        close_chunk(storage)


_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, record length, start and end time, uncompressed size and CRC (0)
_INDEX_HEAD = struct.Struct("<BQHI")  # MessageIndex: opcode, record length, channel, the pairs' byte length


def _new_index() -> array:
    return array("Q")


def adopt_chunk(storage) -> None:
    """Keep the pending chunk's message index as flat arrays of (log time, offset) pairs, as close_chunk packs it.

    rosbags keeps a list of tuples a channel, which its writer packs two integers at a time.  Call once the
    connections are added (their records are in the first chunk); then write with :func:`append_message`,
    flush with :func:`close_chunk` and end with :func:`finish_bag`, never with rosbags' own ``write``.
    """
    chunk = storage.chunk
    chunk.msgs = defaultdict(_new_index, {cid: array("Q", chain.from_iterable(pairs)) for cid, pairs in chunk.msgs.items()})


def close_chunk(storage) -> None:
    """``rosbags``' MCAP ``close_chunk`` (0.11.9) with the same bytes: each record written in two calls.

    rosbags copies the chunk into a new buffer (1 ms for 1 MiB) and writes the index of a chunk two integers
    at a time (about 3 ms for the 2,500 messages of half a second at 1024 Hz, a realtime run's deadline
    missed three times over at every flush; 1.6 ms at the median with the index packed in one call, the
    cause of two thirds of a realtime run's misses here).  Here a record is its packed head and its data,
    and the index is an array's bytes (see :func:`adopt_chunk`).
    """
    from rosbags.rosbag2.storage_mcap import PendingChunk, write_string, write_uint16, write_uint32, write_uint64

    chunk = storage.chunk
    data = storage.compressor(chunk.bio.getvalue())
    name = storage.compression.encode()
    out = storage.bio
    chunk_start = out.tell()
    body = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(data)
    out.write(_CHUNK_HEAD.pack(0x06, body, chunk.message_start_time, chunk.message_end_time, chunk.bio.tell(), 0)
              + struct.pack("<I", len(name)) + name + struct.pack("<Q", len(data)))
    out.write(data)
    chunk_end = out.tell()
    offsets = []
    for cid, pairs in chunk.msgs.items():
        offsets.append((cid, out.tell()))
        raw = pairs.tobytes()
        out.write(_INDEX_HEAD.pack(0x07, 2 + 4 + len(raw), cid, len(raw)))
        out.write(raw)
    rec = BytesIO()
    write_uint64(rec, chunk.message_start_time)
    write_uint64(rec, chunk.message_end_time)
    write_uint64(rec, chunk_start)
    write_uint64(rec, chunk_end - chunk_start)
    write_uint32(rec, len(offsets) * 10)
    for cid, offset in offsets:
        write_uint16(rec, cid)
        write_uint64(rec, offset)
    write_uint64(rec, out.tell() - chunk_end)
    write_string(rec, storage.compression)
    write_uint64(rec, len(data))
    write_uint64(rec, chunk.bio.tell())
    storage.chunks.append(rec)
    storage.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(_new_index))


def finish_bag(writer) -> None:
    """Close the pending chunk (ours: rosbags' close_chunk cannot read the flat index), then the bag."""
    storage = writer.storage
    if storage is not None and storage.chunk.bio.tell():
        close_chunk(storage)
    writer.close()


def main(args=None) -> int:
    return common.run_node(Recorder, args)
