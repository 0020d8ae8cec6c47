"""rosbag2 (MCAP) bags of et-isolation runs, written and read with rosbags, without ROS.

Types come from the msgs_schema ``.msg`` files (the installed share
directory, else the source tree) when writing, and from the definitions the
bag itself carries when reading, so any bag we wrote can be read anywhere.

Examples
--------
>>> sorted(message_definitions())
['msgs_schema/msg/ControllerStatus', 'msgs_schema/msg/SampleBlock', 'msgs_schema/msg/Step']
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from offline_opt.config import ConfigError
from offline_opt.runtime.cdr import BlockLayout

SOURCE_MSG_DIR = Path(__file__).resolve().parents[2] / "msgs_schema" / "msg"


class BagFormatError(ValueError):
    """A bag's bytes are not a whole, well-formed MCAP (cut, corrupt, or of a layout this reader does not know).

    The only error the readers below raise for a bad file: the analysis turns it, and only it, into the user's
    "a truncated bag?" message; anything else is a bug and keeps its traceback.
    """


def _msg_dir() -> Path:
    try:
        from ament_index_python.packages import get_package_share_directory

        d = Path(get_package_share_directory("msgs_schema")) / "msg"
        if d.is_dir():
            return d
    except Exception:  # not installed, or no ament index: the source tree has the same files
        pass
    return SOURCE_MSG_DIR


def message_definitions() -> dict[str, str]:
    """{'msgs_schema/msg/Name': text of Name.msg}."""
    return {f"msgs_schema/msg/{p.stem}": p.read_text() for p in sorted(_msg_dir().glob("*.msg"))}


def typestore_with_schema():
    """The ROS 2 Jazzy typestore plus our messages."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in message_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def typestore_from_bag(reader):
    """The Jazzy typestore plus every type whose definition the bag carries.

    A definition that does not parse is read with the store's own type of that name, with a warning; with
    no such type, the bag is refused (ConfigError naming the topic and type).
    """
    import warnings

    from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    where = getattr(reader, "path", "the bag")
    for conn in reader.connections:
        if conn.msgdef and conn.msgdef.data:
            try:
                types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            except TypesysError as exc:
                if conn.msgtype not in store.types:
                    raise ConfigError(f"{where}: topic {conn.topic}: the bag's definition of {conn.msgtype} does "
                                      f"not parse ({type(exc).__name__}: {exc}), and no known type has that "
                                      f"name") from None
                # An IDL or concatenated definition of a standard type: the store's own is the same type.
                warnings.warn(f"{where}: topic {conn.topic}: the bag's definition of {conn.msgtype} does not "
                              f"parse ({type(exc).__name__}); reading it with ROS 2 Jazzy's own definition",
                              stacklevel=2)
    store.register(types)
    return store


def open_reader(path):
    """A rosbags reader on a whole bag; a clear error for a missing, partial or corrupt one."""
    from rosbags.rosbag2 import Reader

    path = Path(path)
    bag_info(path)  # a folder with a readable metadata.yaml, or a clear error
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:
        raise ConfigError(f"{path}: cannot open the bag ({exc}): a truncated or corrupt MCAP?") from None
    return reader


def bag_info(path) -> dict:
    """What metadata.yaml says of a bag: storage, file paths, duration (ns), topics {name: (type, count)}.

    Read without opening the MCAP: rosbags' Reader loads the whole message index on open (hundreds of MB
    for an hour at 1024 Hz).
    """
    import yaml

    path = Path(path)
    if not path.is_dir():
        raise ConfigError(f"{path}: not a bag directory")
    meta = path / "metadata.yaml"
    if not meta.exists():
        raise ConfigError(f"{path}: no metadata.yaml: the bag was not closed (a crashed run?); "
                          f"try: etiso bag repair {path}")
    try:
        info = (yaml.safe_load(meta.read_text()) or {}).get("rosbag2_bagfile_information") or {}
        topics = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], int(t.get("message_count", 0)))
                  for t in info.get("topics_with_message_count") or []}
        return {"storage": info.get("storage_identifier"),
                "paths": [path / p for p in info.get("relative_file_paths") or []],
                "duration_ns": int((info.get("duration") or {}).get("nanoseconds", 0)), "topics": topics,
                "custom_data": info.get("custom_data") or {}}
    except (yaml.YAMLError, AttributeError, KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{meta}: not a rosbag2 metadata file ({type(exc).__name__}: {exc})") from None


def stream_messages(bag, topics):
    """(topic, log_time, raw) of ``topics``, in the order the recorder wrote them, one chunk at a time.

    rosbags' ``Reader.messages`` merges every chunk by log time and so holds all of them in memory at
    once (a one-hour bag: several GB).  The analysis needs only each topic's own order, which is the
    order of the file, so the MCAP files are read as a stream of records.  Other storage: rosbags'.
    """
    info = bag_info(bag)
    if info["storage"] != "mcap" or not info["paths"]:
        from rosbags.rosbag2 import ReaderError

        reader = open_reader(bag)
        try:
            for conn, t, raw in reader.messages(connections=[c for c in reader.connections if c.topic in topics]):
                yield conn.topic, t, raw
        except ReaderError as exc:
            raise BagFormatError(f"{bag}: {exc}") from exc
        finally:
            reader.close()
        return
    by_topic = {t: t for t in topics}
    for path in info["paths"]:
        yield from _mcap_messages(path, by_topic)


MCAP_MAGIC = b"\x89MCAP0\r\n"


def _mcap_messages(path: Path, by_topic: dict):
    """The messages of one MCAP file, read record by record, one chunk in memory at a time.

    Top-level records: opcode (1 byte), length (uint64), body.  Chunks (0x06) are opened in place
    (:func:`_chunk_messages`); message indexes (0x07) and the summary are skipped by their length.
    A record that runs past the end of the file means the file was cut: BagFormatError.
    """
    import struct

    wanted: dict[int, object] = {}
    with open(path, "rb") as f:
        try:
            for op, body in _top_level_records(f, path, read={0x04, 0x06}):
                if op == 0x06:  # Chunk
                    yield from _chunk_messages(body, wanted, by_topic, path)
                elif op == 0x04:  # Channel outside a chunk
                    _channel(body, 0, wanted, by_topic)
        except (struct.error, UnicodeDecodeError) as exc:  # a record shorter than its own fields say
            raise BagFormatError(f"{path}: a record is cut short or corrupt ({exc})") from exc


def _top_level_records(f, path, read=frozenset()):
    """(opcode, body) of each top-level record of an open MCAP file, from its magic to its footer: the body
    for the opcodes in ``read``, None for the others (skipped by their length).  A record that runs past
    the end of the file means the file was cut: BagFormatError."""
    import struct

    head = struct.Struct("<BQ").unpack
    if f.read(8) != MCAP_MAGIC:
        raise BagFormatError(f"{path}: not an MCAP file (bad magic)")
    while True:
        h = f.read(9)
        if len(h) < 9:
            if h:
                raise BagFormatError(f"{path}: cut in a record header")
            return
        op, length = head(h)
        if op == 0x02:  # Footer: only the closing magic follows
            return
        if op in read:
            body = f.read(length)
            if len(body) < length:
                raise BagFormatError(f"{path}: a record (opcode 0x{op:02x}) is cut short ({len(body)} of {length} bytes)")
            yield op, body
        else:
            here = f.tell()
            f.seek(length, 1)
            if here + length > _size(f):
                raise BagFormatError(f"{path}: a record runs past the end of the file")
            yield op, None


def _size(f) -> int:
    import os

    return os.fstat(f.fileno()).st_size


def _channel(buf, body: int, wanted: dict, by_topic: dict) -> None:
    """A Channel record: id (uint16), schema id (uint16), topic (string, uint32 length)."""
    import struct

    cid, _schema, n = struct.unpack_from("<HHI", buf, body)
    topic = bytes(buf[body + 8:body + 8 + n]).decode()
    if topic in by_topic:
        wanted[cid] = by_topic[topic]


def _chunk_messages(body: bytes, wanted: dict, by_topic: dict, path):
    """The message records of one chunk body (start and end time, sizes, crc, compression, records).

    Message body: channel id (uint16), sequence (uint32), log time and publish time (uint64), data.
    """
    import struct

    records = _chunk_records(body, path)
    buf = memoryview(records)
    head = struct.Struct("<BQ").unpack_from
    msg = struct.Struct("<HIQ").unpack_from
    pos, end = 0, len(buf)
    while pos + 9 <= end:
        op, length = head(buf, pos)
        rec = pos + 9
        pos = rec + length
        if pos > end:
            raise BagFormatError(f"{path}: a record runs past the end of its chunk ({pos} > {end})")
        if op == 0x05:
            cid, _seq, log_time = msg(buf, rec)
            conn = wanted.get(cid)
            if conn is not None:
                yield conn, log_time, buf[rec + 22:pos]
        elif op == 0x04:
            _channel(buf, rec, wanted, by_topic)


def stream_sample_blocks(bag, topics):
    """The SampleBlocks of ``topics`` in batches, in each topic's order, one chunk in memory at a time.

    Yields ``(topic, first_index, samples, data, rate, channels)``: the messages' first indices and sample
    counts (arrays of k), and their samples stacked, shape (samples.sum(), channels).  In an MCAP file the
    chunk's message index (written after each chunk) gives every message's offset, and the messages of
    one topic and one size share their layout: their indices and samples are gathered with numpy, not
    parsed one by one (about 40x faster on the graph's one-sample messages).  A chunk without an index,
    a message of another layout, or another storage: one message at a time (SampleBlockParser).
    """
    info = bag_info(bag)
    if info["storage"] != "mcap" or not info["paths"]:
        parser = SampleBlockParser()
        for topic, _t, raw in stream_messages(bag, topics):
            yield (topic, *_one_block(parser, raw))
        return
    for path in info["paths"]:
        yield from _mcap_sample_blocks(path, set(topics))


def _one_block(parser, raw):
    first, rate, channels, n, data = parser.parse(raw)
    return np.array([first], np.int64), np.array([n], np.int64), np.array(data), rate, channels


def _mcap_sample_blocks(path: Path, topics: set):
    """:func:`stream_sample_blocks` of one MCAP file: a chunk is kept until its message indexes are read."""
    import struct

    wanted: dict[int, str] = {}
    known: set[int] = set()
    channels = _summary_channels(path)  # the writer puts the channels in the first chunk; the summary lists them
    if channels is not None:
        known.update(channels)
        wanted.update({cid: topic for cid, topic in channels.items() if topic in topics})
    with open(path, "rb") as f:
        try:
            yield from _mcap_block_records(f, path, wanted, known, topics)
        except (struct.error, UnicodeDecodeError) as exc:  # a record or message shorter than its fields say
            raise BagFormatError(f"{path}: a record is cut short or corrupt ({exc})") from exc


def _mcap_block_records(f, path, wanted: dict, known: set, topics: set):
    """The record loop of :func:`_mcap_sample_blocks`: a chunk waits for the message indexes after it."""
    import struct

    parser = SampleBlockParser()
    pending, index = None, {}
    layouts: dict = {}  # (topic, size) -> _RunLayout, kept across the file's chunks

    def flush():
        if pending is not None:
            yield from _chunk_sample_blocks(pending, index, wanted, known, topics, parser, path, layouts)

    for op, body in _top_level_records(f, path, read={0x04, 0x06, 0x07}):
        if op == 0x07 and pending is not None:  # MessageIndex: channel id, then (log time, offset) pairs
            cid, n = struct.unpack_from("<HI", body, 0)
            index[cid] = np.frombuffer(body, "<u8", count=n // 8, offset=6).reshape(-1, 2)[:, 1]
            continue
        yield from flush()
        pending, index = None, {}
        if op == 0x06:  # Chunk
            pending = body
        elif op == 0x04:  # Channel outside a chunk
            (cid,) = struct.unpack_from("<H", body, 0)
            known.add(cid)
            _channel(body, 0, wanted, {t: t for t in topics})
    yield from flush()


def _summary_channels(path: Path) -> dict[int, str] | None:
    """{channel id: topic} from the MCAP summary section (the footer points to it); None without one."""
    import struct

    size = path.stat().st_size
    footer_len = 9 + 8 + 8 + 4
    if size < 8 + footer_len + 8:
        return None
    with open(path, "rb") as f:
        f.seek(size - 8 - footer_len)
        footer = f.read(footer_len)
        if f.read(8) != MCAP_MAGIC or footer[0] != 0x02:
            return None
        summary_start, offsets_start = struct.unpack_from("<QQ", footer, 9)
        if summary_start == 0:
            return None
        f.seek(summary_start)
        section = f.read((offsets_start or size - 8 - footer_len) - summary_start)
    out, pos = {}, 0
    while pos + 9 <= len(section):
        op, length = struct.unpack_from("<BQ", section, pos)
        if op == 0x04:
            cid, _schema, n = struct.unpack_from("<HHI", section, pos + 9)
            out[cid] = section[pos + 17:pos + 17 + n].decode()
        pos += 9 + length
    return out


def _chunk_records(body: bytes, path) -> bytes:
    """The decompressed records of a chunk body."""
    import struct

    try:
        _t0, _t1, size_u, _crc, n = struct.unpack_from("<QQQII", body, 0)
        compression = body[32:32 + n].decode()
        (records_len,) = struct.unpack_from("<Q", body, 32 + n)
    except (struct.error, UnicodeDecodeError) as exc:
        raise BagFormatError(f"{path}: a chunk's header is cut short or corrupt ({exc})") from exc
    records = body[40 + n:40 + n + records_len]
    if len(records) < records_len:
        raise BagFormatError(f"{path}: a chunk's records are cut short ({len(records)} of {records_len} bytes)")
    if compression == "zstd":
        import zstandard

        try:
            return zstandard.ZstdDecompressor().decompress(records, max_output_size=size_u)
        except zstandard.ZstdError as exc:
            raise BagFormatError(f"{path}: a zstd chunk does not decompress ({exc})") from exc
    if compression == "lz4":
        import lz4.frame

        try:
            return lz4.frame.decompress(records)
        except RuntimeError as exc:  # lz4.frame's error for corrupt data
            raise BagFormatError(f"{path}: an lz4 chunk does not decompress ({exc})") from exc
    if compression:
        raise BagFormatError(f"{path}: chunk compression {compression!r} is not supported")
    return records


def _gather(buf: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """Rows of ``width`` bytes of ``buf`` from each of ``starts``: shape (len(starts), width), uint8.

    Rows of a zero-copy sliding-window view: a row gather, not a (rows, width) index array (16x faster for
    the 100-byte middles of the blocks' checks).
    """
    # the view made directly: sliding_window_view's checks cost 45 us a call, 1 s of an hour's reading
    windows = np.ndarray((buf.size - width + 1, width), np.uint8, buffer=buf, strides=(1, 1))
    return windows[starts]


def _chunk_sample_blocks(body, index, wanted, known, topics, parser, path, layouts: dict):
    """One chunk's blocks, per topic; with its index, vectorised by message size."""
    if not index or any(cid not in known for cid in index):  # no index, or a channel defined in the chunk
        batches: dict[str, list] = {}
        for topic, _t, raw in _chunk_messages(body, wanted, {t: t for t in topics}, path):
            batches.setdefault(topic, []).append(_one_block(parser, raw))
        for topic, blocks in batches.items():
            yield from _joined(topic, blocks)
        return
    records = _chunk_records(body, path)
    buf = np.frombuffer(records, np.uint8)
    for cid, offsets in sorted(index.items()):
        topic = wanted.get(cid)
        if topic is None or offsets.size == 0:
            continue
        offsets = np.sort(offsets.astype(np.int64))
        if offsets[-1] + 9 > buf.size or np.any(buf[offsets] != 0x05):
            raise BagFormatError(f"{path}: a message index points outside its chunk's messages")
        lengths = _gather(buf, offsets + 1, 8).view("<u8")[:, 0].astype(np.int64)
        if np.any(offsets + 9 + lengths > buf.size):
            raise BagFormatError(f"{path}: a record runs past the end of its chunk")
        starts = offsets + 9 + 22  # opcode, length; channel id, sequence, log and publish time
        runs = np.flatnonzero(np.diff(lengths)) + 1
        for lo, hi in zip(np.r_[0, runs], np.r_[runs, offsets.size]):  # runs of one size, in file order
            yield from _same_size_blocks(topic, records, buf, starts[lo:hi], int(lengths[lo]) - 22, parser, layouts)


class _RunLayout:
    """The layout that messages of one topic and one size share, from the first one parsed: where first_index
    and the samples are, and a template of every other byte (the stamp aside), compared a word at a time."""

    def __init__(self, raw0: bytes, rate, channels, n: int):
        self.rate, self.channels, self.n, self.width = rate, channels, n, len(channels)
        size = len(raw0)
        self.words = -(-size // 8)
        layout = BlockLayout.of(raw0)
        self.first_at = layout.first_index_at
        self.data_at = size - 8 * n * self.width
        # Everything but the stamp (bytes 4-12), first_index, the samples and the alignment's padding (which a
        # writer need not zero: rosbags' does not) must be the first message's: the encapsulation, frame id;
        # rate, channels, units, samples_per_channel and the data's length.
        keep = np.zeros(8 * self.words, np.uint8)
        keep[:size] = 0xFF
        keep[4:12] = 0
        keep[self.first_at:self.first_at + 8] = 0
        keep[self.data_at:size] = 0
        for lo, hi in layout.padding:
            keep[lo:hi] = 0
        template = np.zeros(8 * self.words, np.uint8)
        template[:size] = np.frombuffer(raw0, np.uint8)
        self.mask = keep.view("<u8")
        self.template = (template & keep).view("<u8")
        self._tiled = 0

    def matching(self, rows: np.ndarray) -> int:
        """How many rows (uint8, of 8 x words bytes) from the first are the template's but for the stamp, index,
        samples and padding.

        On the rows flattened, against the mask and template tiled to as many rows: a row of 15 words broadcast
        against them made numpy loop 15 elements at a time (4x slower)."""
        k = rows.shape[0]
        if k > self._tiled:
            self._tiled = max(k, 2 * self._tiled)
            self._masks, self._templates = np.tile(self.mask, self._tiled), np.tile(self.template, self._tiled)
        words = rows.reshape(-1).view("<u8")
        kept = np.bitwise_and(words, self._masks[:words.size])
        if np.array_equal(kept, self._templates[:words.size]):
            return k
        return int(np.argmax(kept != self._templates[:words.size])) // self.words


def _same_size_blocks(topic, records, buf, starts, size, parser, layouts: dict) -> list:
    """k messages of one topic and one size: the topic's first of this size parsed, the others gathered and
    compared with it (a layout kept per topic and size across chunks: the parse was a quarter of the reading).
    Where the layout changes within the run, the messages from there on are compared with the first of them."""
    # every message whole, in one gather (a gather a field was 5x the calls), to a whole number of words: the
    # last one's few bytes past it are the chunk's next record, or (at its end) read with bytes of their own
    words = -(-size // 8)
    if starts[-1] + 8 * words <= buf.size:
        rows = _gather(buf, starts, 8 * words)
    else:
        rows = np.zeros((starts.size, 8 * words), np.uint8)
        rows[:, :size] = _gather(buf, starts, size)
    out, at = [], 0
    while at < starts.size:
        lay = layouts.get((topic, size))
        same = 0 if lay is None else lay.matching(rows[at:])
        if same == 0:  # the topic's first message of this size, or its layout changed here
            raw0 = bytes(records[starts[at]:starts[at] + size])
            _first0, rate, channels, n, data0 = parser.parse(raw0)
            if not channels or data0.size != n * len(channels):  # not a layout to gather: the rest one by one
                return out + _joined(topic, [_one_block(parser, records[s:s + size]) for s in starts[at:]])
            lay = layouts[(topic, size)] = _RunLayout(raw0, rate, channels, n)
            same = lay.matching(rows[at:])  # at least the message it was made of
        part = rows[at:at + same]
        firsts = np.ascontiguousarray(part[:, lay.first_at:lay.first_at + 8]).view("<u8")[:, 0].astype(np.int64)
        data = np.ascontiguousarray(part[:, lay.data_at:size]).view("<f8").reshape(-1, lay.width)
        out.append((topic, firsts, np.full(same, lay.n, np.int64), data, lay.rate, lay.channels))
        at += same
    return out


def _joined(topic, blocks) -> list:
    """Messages parsed one by one, as batches: one per run of the same rate and channels."""
    out, run = [], [blocks[0]]
    for b in blocks[1:]:
        if b[3] == run[0][3] and b[4] == run[0][4]:
            run.append(b)
        else:
            out.append(run)
            run = [b]
    out.append(run)
    return [(topic, np.concatenate([b[0] for b in r]), np.concatenate([b[1] for b in r]),
             np.concatenate([b[2] for b in r]), r[0][3], r[0][4]) for r in out]


def read_channels(path, topic: str) -> dict[str, np.ndarray]:
    """Every channel of a SampleBlock topic, concatenated in index order; checks the indices have no gap."""
    reader = open_reader(path)
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise ConfigError(f"{path}: no topic {topic} in the bag (it has {sorted({c.topic for c in reader.connections})})")
        store = typestore_from_bag(reader)
        chunks, channels, expected = [], None, None
        for conn, _t, raw in reader.messages(connections=conns):
            m = store.deserialize_cdr(raw, conn.msgtype)
            if channels is None:
                channels, expected = list(m.channels), m.first_index
            if m.first_index != expected:
                raise ConfigError(f"{path}: {topic}: sample index {m.first_index} where {expected} was expected")
            expected += m.samples_per_channel
            chunks.append(np.asarray(m.data, float).reshape(m.samples_per_channel, len(channels)))
    finally:
        reader.close()
    data = np.concatenate(chunks) if chunks else np.zeros((0, 0))
    return {name: data[:, i] for i, name in enumerate(channels or [])}


def parse_sample_block(raw: bytes):
    """(first_index, sample_rate_hz, channels, n, data) of a serialised SampleBlock, without a typestore.

    The layout walked by :class:`offline_opt.runtime.cdr.BlockLayout` (the one walk of it, the recorder's too);
    ~20x faster than deserialising; data is a numpy view of shape (n, channels).
    """
    import struct

    layout = BlockLayout.of(raw)
    first, fs = struct.unpack_from("<Qd", raw, layout.first_index_at)
    (samples,) = struct.unpack_from("<I", raw, layout.samples_at)
    (count,) = struct.unpack_from("<I", raw, layout.count_at)
    if layout.data_at + 8 * count > len(raw):
        raise BagFormatError(f"a SampleBlock message is cut short ({len(raw)} bytes, its data needs "
                             f"{layout.data_at + 8 * count})")
    data = np.frombuffer(raw, dtype="<f8", count=count, offset=layout.data_at)
    channels = list(layout.channels)
    return first, fs, channels, samples, data.reshape(samples, len(channels)) if channels else data


class SampleBlockParser:
    """:func:`parse_sample_block` for a stream of messages, with the layout of each message size cached.

    A topic's messages share their frame id, channels and units, so a message
    of a size seen before has its index, count and samples at the same byte
    offsets: the frame id and the rest of the header (rate, channels, units, counts) are compared (two
    bytes comparisons) rather than
    parsed again.  About 8x faster on the graph's one-sample messages.
    """

    def __init__(self):
        import struct

        self._layouts: dict[int, tuple] = {}
        self._index = struct.Struct("<Q").unpack_from

    def parse(self, raw):
        """(first_index, n, data (n, channels)) of a serialised SampleBlock, and its rate and channels."""
        layout = self._layouts.get(len(raw))
        if layout is not None:
            frame, rest, first_at, data_at, n, width, rate, channels = layout
            # all but the stamp, first_index and the samples: frame id, then rate, channels, units and counts
            if raw[12:first_at] == frame and raw[first_at + 8:data_at] == rest:
                data = np.frombuffer(raw, dtype="<f8", count=n * width, offset=data_at).reshape(n, width)
                return self._index(raw, first_at)[0], rate, channels, n, data
        raw = bytes(raw)  # a memoryview of a chunk: parse a copy, once per layout
        first, rate, channels, n, data = parse_sample_block(raw)
        width = len(channels)
        if width and data.size == n * width:
            data_at = len(raw) - 8 * n * width
            first_at = BlockLayout.of(raw).first_index_at
            self._layouts[len(raw)] = (raw[12:first_at], raw[first_at + 8:data_at], first_at, data_at, n, width,
                                       rate, channels)
        return first, rate, channels, n, data
