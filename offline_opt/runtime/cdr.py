"""cdr: a SampleBlock's serialised form (little-endian CDR, as rmw_fastrtps writes it), read and written without rclpy.

The one walk of the layout: the nodes (the recorder's canonical bytes, the in-process encoder, the replay)
and the bag reader (:mod:`offline_opt.analysis.bag_io`) both use :class:`BlockLayout`.  Standard library only,
so the controller node on a rig loads it with the runtime.

Two things rclpy cannot do cheaply:

* :class:`BlockLayout` finds where the fields of a serialised block sit, once
  per layout (frame_id, channels, units), so the recorder reads a block's
  index and length at fixed offsets and zeroes its alignment padding: Fast-CDR
  leaves the padding bytes uninitialised (seen here: two processes serialise
  the same message with different padding), which would make two bags of one
  seed differ in bytes that carry nothing.
* :class:`BlockEncoder` writes a block from its fields with zero padding: the
  in-process path (:mod:`intra_process`) hands the recorder these bytes,
  the same bytes the DDS path gives once its padding is zeroed.

Layout (alignment counted from the end of the 4-byte encapsulation header):
stamp (int32, uint32), frame_id (string), first_index (uint64),
sample_rate_hz (float64), channels and units (string[]),
samples_per_channel (uint32), data (float64[]).

Examples
--------
>>> enc = BlockEncoder("plant_sim", ("x", "theta"), ("m", "rad"), 1024.0)
>>> raw = enc.encode(5, stamp_of(5, 1024.0), 1, [1.0, 2.0])
>>> layout = BlockLayout.of(raw)
>>> layout.extent(raw)
(5, 1)
"""
from __future__ import annotations

import struct

_BASE = 4  #: CDR alignment is counted from the end of the encapsulation header


def _align(pos: int, n: int) -> int:
    return pos + (-(pos - _BASE)) % n


def _u32(raw, pos: int) -> tuple[int, int]:
    return int.from_bytes(raw[pos:pos + 4], "little"), pos + 4


class BlockLayout:
    """Offsets of one SampleBlock layout: the fixed fields, the padding, where the data start.

    ``key`` is every byte before the data that does not change from block to
    block of one publisher (frame_id, the rate, channels and units, padding
    zeroed): :meth:`matches` tells whether another block has this layout.
    """

    __slots__ = ("first_index_at", "rate_at", "samples_at", "count_at", "data_at", "padding", "key_spans", "key",
                 "channels", "units")

    def __init__(self, first_index_at, samples_at, count_at, data_at, padding, key_spans, key, rate_at=0,
                 channels=(), units=()):
        self.first_index_at, self.samples_at, self.count_at, self.data_at = first_index_at, samples_at, count_at, data_at
        self.padding, self.key_spans, self.key = padding, key_spans, key
        self.rate_at, self.channels, self.units = rate_at, channels, units

    @classmethod
    def of(cls, raw) -> "BlockLayout":
        """Walk one serialised block (the slow path: once per layout)."""
        padding = []

        def align(pos, n):
            to = _align(pos, n)
            if to > pos:
                padding.append((pos, to))
            return to

        pos = _BASE + 8
        n, pos = _u32(raw, pos)
        pos += n
        frame_end = pos
        pos = align(pos, 8)
        first_index_at = pos
        pos += 8
        rate_at = pos  # already 8-aligned after a uint64
        pos += 8
        names = []
        for _ in range(2):  # channels, then units: string[] (each string's length counts its NUL)
            pos = align(pos, 4)
            count, pos = _u32(raw, pos)
            strings = []
            for _ in range(count):
                pos = align(pos, 4)
                n, pos = _u32(raw, pos)
                strings.append(bytes(raw[pos:pos + n - 1]).decode())
                pos += n
            names.append(tuple(strings))
        pos = align(pos, 4)
        samples_at = pos
        pos += 4
        count_at = pos  # 4-aligned after a uint32
        pos += 4
        data_at = align(pos, 8)
        padding = tuple(padding)
        key_spans = ((_BASE + 8, frame_end), (rate_at, samples_at))
        layout = cls(first_index_at, samples_at, count_at, data_at, padding, key_spans, b"", rate_at, *names)
        layout.key = layout._key(layout.zero_padding(raw))
        return layout

    def _key(self, raw) -> bytes:
        return b"".join(bytes(raw[a:b]) for a, b in self.key_spans)

    def zero_padding(self, raw) -> bytearray:
        """A copy of ``raw`` with every padding byte before the data set to 0."""
        out = bytearray(raw)
        for a, b in self.padding:
            out[a:b] = bytes(b - a)
        return out

    def matches(self, canonical) -> bool:
        """Whether a block (padding already zeroed) has this layout: same fixed bytes, enough data."""
        if len(canonical) < self.data_at:
            return False
        if self._key(canonical) != self.key:
            return False
        count = int.from_bytes(canonical[self.count_at:self.count_at + 4], "little")
        return len(canonical) == self.data_at + 8 * count

    def extent(self, raw) -> tuple[int, int]:
        """(first_index, samples_per_channel) of a block of this layout."""
        return (int.from_bytes(raw[self.first_index_at:self.first_index_at + 8], "little"),
                int.from_bytes(raw[self.samples_at:self.samples_at + 4], "little"))


class BlockCanonicaliser:
    """Blocks of one topic with their padding zeroed, the layout walked once per layout (not per block)."""

    def __init__(self, zeroed: bool = False):
        self.layout: BlockLayout | None = None
        self.zeroed = zeroed  #: the blocks come from a BlockEncoder: padding is zero, only the extent is read

    def __call__(self, raw) -> tuple[bytes, int, int]:
        """(canonical bytes, first_index, samples_per_channel) of one serialised block."""
        layout = self.layout
        if self.zeroed and layout is not None:
            first, n = layout.extent(raw)
            return raw, first, n
        if layout is not None:
            out = layout.zero_padding(raw)
            if layout.matches(out):
                first, n = layout.extent(out)
                return bytes(out), first, n
        layout = self.layout = BlockLayout.of(raw)
        out = layout.zero_padding(raw)
        first, n = layout.extent(out)
        return bytes(out), first, n


def _string(s: str) -> bytes:
    b = s.encode() + b"\0"
    return struct.pack("<I", len(b)) + b


class BlockEncoder:
    """Serialise blocks of one publisher (fixed frame_id, channels, units) with zero padding."""

    def __init__(self, frame_id: str, channels, units, sample_rate_hz: float):
        out = bytearray(b"\x00\x01\x00\x00")  # CDR little-endian encapsulation
        out += bytes(8)  # stamp
        out += _string(frame_id)

        def pad(n):
            out.extend(bytes(_align(len(out), n) - len(out)))

        pad(8)
        self.first_index_at = len(out)
        out += bytes(8)
        out += struct.pack("<d", float(sample_rate_hz))
        for seq in (channels, units):
            pad(4)
            out += struct.pack("<I", len(seq))
            for s in seq:
                pad(4)
                out += _string(s)
        pad(4)
        self.samples_at = len(out)
        out += bytes(4)
        self.count_at = len(out)
        out += bytes(4)
        pad(8)
        self.head = bytes(out)
        # the fixed bytes between the variable fields, for one pack a block (a copy of the head and four
        # pack_into calls were 2.5 us a message, four messages a sample of a lockstep run)
        self._between = (self.head[:_BASE], self.head[_BASE + 8:self.first_index_at],
                         self.head[self.first_index_at + 8:self.samples_at])
        self._tail = self.head[self.count_at + 4:]
        self._structs: dict[int, struct.Struct] = {}

    def _struct(self, values: int) -> struct.Struct:
        lead, frame, middle = self._between
        s = self._structs[values] = struct.Struct(f"<{len(lead)}siI{len(frame)}sQ{len(middle)}sII{len(self._tail)}s"
                                                  f"{values}d")
        return s

    def encode(self, first_index: int, stamp_ns: int, samples_per_channel: int, data) -> bytes:
        """The bytes of one block (``data`` sample-major, as in the message)."""
        values = len(data)
        s = self._structs.get(values) or self._struct(values)
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        lead, frame, middle = self._between
        return s.pack(lead, sec, nsec, frame, first_index, middle, samples_per_channel, values, self._tail, *data)


def stamp_of(index: int, fs: float) -> int:
    """The stamp (ns) of sample ``index`` at ``fs``: exact for an integer rate.  The graph's one formula: blocks,
    grants and the controller's status all stamp sample k with it (:func:`stamp_sec_nsec`).

    >>> stamp_of(1, 1024.0), stamp_of(3, 3.0), stamp_of(1, 3.5)
    (976562, 1000000000, 285714286)
    """
    return (index * 1_000_000_000) // int(fs) if float(fs).is_integer() else int(round(index / fs * 1e9))


def stamp_sec_nsec(index: int, fs: float) -> tuple[int, int]:
    """(sec, nanosec) of :func:`stamp_of`, as a header's stamp holds it."""
    return divmod(stamp_of(index, fs), 1_000_000_000)


def block_extent(raw) -> tuple[int, int]:
    """(first_index, samples_per_channel) of one serialised SampleBlock, read off the CDR without deserialising it."""
    return BlockLayout.of(raw).extent(raw)
