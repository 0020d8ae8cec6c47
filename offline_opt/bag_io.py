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

from .config import ConfigError

SOURCE_MSG_DIR = Path(__file__).resolve().parents[1] / "msgs_schema" / "msg"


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
    """The Jazzy typestore plus every type whose definition the bag carries."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for conn in reader.connections:
        if conn.msgdef and conn.msgdef.data:
            try:
                types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            except Exception:  # an IDL or concatenated definition: fall back to the store's own types
                continue
    store.register(types)
    return store


def open_reader(path):
    """A rosbags reader on a whole bag; a clear error for a missing, partial or corrupt one."""
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if not path.is_dir():
        raise ConfigError(f"{path}: not a bag directory")
    if not (path / "metadata.yaml").exists():
        raise ConfigError(f"{path}: no metadata.yaml: the bag was not closed (a crashed run?); "
                          f"try: etiso bag repair {path}")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:
        raise ConfigError(f"{path}: cannot open the bag ({exc}): a truncated or corrupt MCAP?") from None
    return reader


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

    ~20x faster than deserialising; data is a numpy view of shape (n, channels).
    """
    import struct

    base = 4
    pos = base + 8

    def align(p, n):
        return p + (-(p - base)) % n

    def u32(p):
        p = align(p, 4)
        return struct.unpack_from("<I", raw, p)[0], p + 4

    n, pos = u32(pos)
    pos += n
    pos = align(pos, 8)
    first, fs = struct.unpack_from("<Qd", raw, pos)
    pos += 16
    names = []
    for _ in range(2):
        count, pos = u32(pos)
        lst = []
        for _ in range(count):
            n, pos = u32(pos)
            lst.append(raw[pos:pos + n - 1].decode())
            pos += n
        names.append(lst)
    samples, pos = u32(pos)
    count, pos = u32(pos)
    pos = align(pos, 8)
    data = np.frombuffer(raw, dtype="<f8", count=count, offset=pos)
    channels = names[0]
    return first, fs, channels, samples, data.reshape(samples, len(channels)) if channels else data
