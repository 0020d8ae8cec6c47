"""What a bad bag may become, and what it may not: only the readers' BagFormatError turns into the analysis'
"a truncated bag?"; a bug elsewhere keeps its type and traceback; a message definition that does not parse
is refused, or read with the store's own type with a warning, never silently."""
import importlib.util
import struct
import types

import pytest

from tests.conftest import ROOT


def _bench():
    spec = importlib.util.spec_from_file_location("bench_analysis", ROOT / "benchmarks" / "analysis.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bag_errors")
    bag = tmp / "bag"
    _bench().write_bag(bag, 12.0, 256.0, tmp / "filters.json")
    return bag


def _first_message_record(data) -> int:
    """The offset of the first Message record (0x05) inside the file's first chunk (0x06), by the MCAP layout:
    records of opcode (1 byte), length (uint64), body; a chunk body of start and end time, uncompressed size,
    crc, compression (string), records length, records (an uncompressed chunk, as rosbags writes here)."""
    pos = 8
    while True:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            break
        pos += 9 + length
    (n,) = struct.unpack_from("<I", data, pos + 9 + 28)
    assert data[pos + 9 + 32:pos + 9 + 32 + n] == b"", "the test expects an uncompressed chunk"
    rec = pos + 9 + 40 + n
    while data[rec] != 0x05:
        rec += 9 + struct.unpack_from("<Q", data, rec + 1)[0]
    return rec


def test_a_corrupt_chunk_is_a_bad_bag(small_bag, tmp_path):
    import shutil

    from offline_opt.analysis.analyze import stream_bag
    from offline_opt.config import ConfigError

    bag = tmp_path / "bag"
    shutil.copytree(small_bag, bag)
    (mcap,) = bag.glob("*.mcap")
    data = bytearray(mcap.read_bytes())
    message = _first_message_record(data)
    struct.pack_into("<Q", data, message + 1, 2**40)  # its length now runs far past its chunk
    mcap.write_bytes(bytes(data))
    with pytest.raises(ConfigError, match="truncated bag"):
        stream_bag(bag)


def test_a_bug_in_the_analysis_is_not_called_a_bad_bag(small_bag, monkeypatch):
    from offline_opt.analysis import streaming_welch
    from offline_opt.analysis.analyze import stream_bag

    def broken_feed(self, x):
        raise ZeroDivisionError("a bug in the Welch code")

    monkeypatch.setattr(streaming_welch.StreamingWelch, "feed", broken_feed)
    with pytest.raises(ZeroDivisionError, match="a bug in the Welch code"):
        stream_bag(small_bag)


def _reader(msgtype, definition):
    conn = types.SimpleNamespace(topic="/odd", msgtype=msgtype, msgdef=types.SimpleNamespace(data=definition))
    return types.SimpleNamespace(path="some/bag", connections=[conn])


def test_an_unparsable_definition_of_an_unknown_type_is_refused():
    from offline_opt.analysis.bag_io import typestore_from_bag
    from offline_opt.config import ConfigError

    with pytest.raises(ConfigError, match=r"some/bag: topic /odd: .*acme_msgs/msg/Odd does not parse"):
        typestore_from_bag(_reader("acme_msgs/msg/Odd", "int32[ x"))


def test_an_unparsable_definition_of_a_known_type_warns_and_uses_the_stores_own():
    from offline_opt.analysis.bag_io import typestore_from_bag

    with pytest.warns(UserWarning, match="std_msgs/msg/Header does not parse"):
        store = typestore_from_bag(_reader("std_msgs/msg/Header", "int32[ x"))
    assert "std_msgs/msg/Header" in store.types
