"""The vectorised bag reader (offline_opt.analysis.bag_io.stream_sample_blocks) against rosbags' reader,
message for message: indices, sample counts and every sample, on a bag that exercises each of its paths."""
import numpy as np


def _write(bag, store, messages):
    """A rosbags MCAP bag of (topic, msgtype, message) in order, small chunks (many of them)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for k, (topic, msgtype, msg) in enumerate(messages):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], k * 1000, store.serialize_cdr(msg, msgtype))


def _messages(store, rng):
    """Three SampleBlock topics interleaved: one-sample messages, blocks of varying length, a frame id and a
    channel name that change half-way (another layout of the same size), and a status topic in between."""
    Block = store.types["msgs_schema/msg/SampleBlock"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Status = store.types["msgs_schema/msg/ControllerStatus"]
    out, next_index = [], {"/a": 0, "/b": 0, "/c": 0}

    def block(topic, n, frame="rig", channels=("x", "theta")):
        first = next_index[topic]
        next_index[topic] += n
        msg = Block(header=Header(stamp=Time(sec=first // 1024, nanosec=0), frame_id=frame), first_index=first,
                    sample_rate_hz=1024.0, channels=list(channels), units=["m", "rad"], samples_per_channel=n,
                    data=rng.standard_normal(2 * n))
        return topic, "msgs_schema/msg/SampleBlock", msg

    for k in range(6000):
        out.append(block("/a", 1, frame="rig" if k < 3000 else "gir"))
        out.append(block("/c", 1, channels=("x", "theta") if k < 3000 else ("y", "theta")))
        if k % 7 == 0:
            out.append(block("/b", int(rng.integers(1, 40))))
        if k % 500 == 0:
            status = Status(header=Header(stamp=Time(sec=k, nanosec=0), frame_id="c"), index=k, state="active",
                            gain=1.0, nonfinite_inputs=0, missing_inputs=0, safe_entries=0, saturations=0,
                            index_gaps=0, duplicates=0, disordered=0)
            out.append(("/status", "msgs_schema/msg/ControllerStatus", status))
    return out


def test_the_vectorised_reader_equals_rosbags_message_for_message(tmp_path, monkeypatch):
    from rosbags.rosbag2 import Reader

    from offline_opt.analysis import bag_io
    from offline_opt.analysis.bag_io import stream_sample_blocks, typestore_with_schema

    parsed = []  # the messages parsed one at a time: after a change of layout too, the runs are gathered
    one_block = bag_io._one_block
    monkeypatch.setattr(bag_io, "_one_block", lambda parser, raw: parsed.append(1) or one_block(parser, raw))

    store = typestore_with_schema()
    bag = tmp_path / "bag"
    _write(bag, store, _messages(store, np.random.default_rng(0)))
    expected = {}
    with Reader(bag) as reader:
        for conn, _t, raw in reader.messages():
            if conn.msgtype.endswith("SampleBlock"):
                m = store.deserialize_cdr(raw, conn.msgtype)
                expected.setdefault(conn.topic, []).append((m.first_index, m.samples_per_channel,
                                                            np.asarray(m.data).reshape(-1, len(m.channels)),
                                                            tuple(m.channels)))
    got, batches = {}, 0
    for topic, firsts, counts, data, rate, channels in stream_sample_blocks(bag, {"/a", "/b", "/c"}):
        batches += 1
        assert rate == 1024.0 and data.shape == (counts.sum(), 2)
        rows = np.split(data, np.cumsum(counts)[:-1])
        got.setdefault(topic, []).extend((int(f), int(n), r, tuple(channels)) for f, n, r in zip(firsts, counts, rows))
    assert set(got) == set(expected) == {"/a", "/b", "/c"}
    for topic in expected:
        assert len(got[topic]) == len(expected[topic]), topic
        for g, e in zip(got[topic], expected[topic]):
            assert g[0] == e[0] and g[1] == e[1] and np.array_equal(g[2], e[2]) and g[3] == e[3], (topic, g[0])
    assert batches < 0.1 * sum(len(v) for v in expected.values())  # batched, not one message at a time
    assert len(parsed) < 0.02 * sum(len(v) for v in expected.values()), len(parsed)
