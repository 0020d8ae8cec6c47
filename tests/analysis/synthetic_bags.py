"""Bags of SampleBlocks written here, without ROS, by rosbags: what a test knows the content of."""
import json

FS = 256.0
BLOCK = 256


def write_blocks_bag(path, topics: dict, run_info: dict, fs: float = FS) -> None:
    """A rosbag2 (MCAP) bag of SampleBlocks at ``fs``: topic -> (channels, units, array (n, channels))."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from offline_opt.analysis.bag_io import typestore_with_schema

    store = typestore_with_schema()
    Block = store.types["msgs_schema/msg/SampleBlock"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as wr:
        wr.set_custom_data("et_isolation.run", json.dumps(run_info))
        conns = {t: wr.add_connection(t, "msgs_schema/msg/SampleBlock", typestore=store) for t in topics}
        n = min(v[2].shape[0] for v in topics.values())
        for first in range(0, n, BLOCK):
            ns = int(first * 1e9 / fs)
            for topic, (channels, units, data) in topics.items():
                part = data[first:first + BLOCK]
                msg = Block(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="test"),
                            first_index=first, sample_rate_hz=fs, channels=list(channels), units=list(units),
                            samples_per_channel=part.shape[0], data=part.reshape(-1).copy())
                wr.write(conns[topic], ns, store.serialize_cdr(msg, "msgs_schema/msg/SampleBlock"))
