"""The start-up left out of the analysis, measured on the record (offline_opt.analysis.analyze.measured_startup_s),
on a bag whose transient is known: white noise of unit spread plus A exp(-t / tau) sin(2 pi f0 t) on theta,
A = 1000, tau = 10 s, f0 = 0.5 Hz.  Its 8 s windows' spread is above 3x the settled record's loudest (about
1.1) until about tau ln(1000 / (3.3 sqrt 2)) = 53 s, so the end found lies between 48 and 72 s.  With it left
out, what is left of the ring in the Welch estimate at f0 is at most a few times the noise there (the measured
rule guards against a start-up that dominates the spread; the modes' rule bounds the rest), and it is 10^4
times less than with the old fixed 8 s."""
import numpy as np
import pytest

FS, SECONDS, TAU, F0, AMP = 256.0, 400.0, 10.0, 0.5, 1000.0


def _write_platform_bag(bag, samples):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from offline_opt.analysis.bag_io import typestore_with_schema

    store = typestore_with_schema()
    Block = store.types["msgs_schema/msg/SampleBlock"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/platform/motion", "msgs_schema/msg/SampleBlock", typestore=store)
        n = 256
        for first in range(0, samples.shape[0], n):
            part = samples[first:first + n]
            t_ns = first * 1_000_000_000 // int(FS)
            msg = Block(header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="rig"),
                        first_index=first, sample_rate_hz=FS, channels=["x", "theta"], units=["m", "rad"],
                        samples_per_channel=part.shape[0], data=part.reshape(-1))
            writer.write(conn, t_ns, store.serialize_cdr(msg, "msgs_schema/msg/SampleBlock"))


@pytest.fixture(scope="module")
def transient_bag(tmp_path_factory):
    rng = np.random.default_rng(11)
    t = np.arange(int(SECONDS * FS)) / FS
    noise = rng.standard_normal((t.size, 2))
    transient = AMP * np.exp(-t / TAU) * np.sin(2 * np.pi * F0 * t)
    bag = tmp_path_factory.mktemp("transient") / "bag"
    _write_platform_bag(bag, noise + np.c_[np.zeros_like(t), transient])
    return bag


def test_the_measured_start_up_ends_where_the_known_transient_does(transient_bag):
    from offline_opt.analysis.analyze import measured_startup_s

    end, length = measured_startup_s(transient_bag)
    assert length == SECONDS
    assert 48.0 <= end <= 72.0, end


def test_with_the_start_up_left_out_the_spectrum_is_the_noises(transient_bag):
    from offline_opt.analysis.analyze import measured_startup_s, stream_bag

    end, _ = measured_startup_s(transient_bag)

    def theta_psd_at_f0(discard_s):
        welch, _fs, _counts, _ = stream_bag(transient_bag, 2048, discard_s)
        f, p = welch["/platform/motion"]["theta"].result()
        band = (f > 0.3) & (f < 0.7)
        return float(np.mean(p[band]))

    white = 2.0 / FS  # one-sided PSD of unit-variance white noise
    left_in, left_out = theta_psd_at_f0(8.0), theta_psd_at_f0(end)
    print(f"theta PSD at {F0} Hz over the white level: {left_in / white:.3g} with 8 s left out, "
          f"{left_out / white:.3g} with the measured {end:g} s")
    assert left_out < 5e-4 * left_in and left_out < 300 * white


def test_a_record_loud_to_its_middle_is_refused_as_too_short(tmp_path):
    from offline_opt.analysis.analyze import measured_startup_s
    from offline_opt.config import ConfigError

    t = np.arange(int(60 * FS)) / FS
    # a ring still 1000x the noise at 30 s: the whole first half is loud against the second
    loud = np.c_[np.exp(-t / 5.0), np.exp(-t / 5.0)] * 1e6 * np.sin(2 * np.pi * F0 * t)[:, None]
    _write_platform_bag(tmp_path / "bag", loud + np.random.default_rng(2).standard_normal(loud.shape))
    with pytest.raises(ConfigError, match="too short to see the start-up end"):
        measured_startup_s(tmp_path / "bag")


def test_one_pass_with_the_start_up_taken_out_after_is_a_pass_from_its_first_segment(transient_bag):
    """etiso analyze's one pass: Welch from the modes' rule (10 s here, off the 8 s windows' grid), the start-up's
    end measured on the way, then the segments that start before it taken out (read again from the bag's
    start).  The result is the Welch estimate of a pass from the first segment at or after the measured end."""
    from offline_opt.analysis.analyze import (PLATFORM, StartupMeter, drop_first_segments, measured_startup_s,
                                              startup_end_s, stream_bag)

    meter = StartupMeter()
    welch, fs, _counts, _ = stream_bag(transient_bag, 2048, 10.0, startup=meter)
    end = startup_end_s(transient_bag, meter)
    assert (end, meter.length_s) == measured_startup_s(transient_bag)
    ratio = drop_first_segments(transient_bag, welch, int(round(end * fs)))
    start = welch[PLATFORM]["theta"].first_sample
    assert (start - 10 * FS) % 1024 == 0 and end * FS <= start < end * FS + 1024  # the pass's grid, from 10 s
    assert ratio > 1e3  # the ring taken out was far louder than the noise left (a difference, not a sum)
    reference, *_ = stream_bag(transient_bag, 2048, start / FS)
    for ch in ("x", "theta"):
        ours, theirs = welch[PLATFORM][ch], reference[PLATFORM][ch]
        assert ours.averages == theirs.averages
        assert np.allclose(ours.result()[1], theirs.result()[1], rtol=1e-9, atol=0), ch


def test_the_meter_fed_in_pieces_is_the_spreads_of_the_whole_record():
    from offline_opt.analysis.analyze import StartupMeter, window_spreads

    x = np.random.default_rng(5).standard_normal((100_000, 2))
    meter = StartupMeter(window_s=1.0)  # 16 samples a window at 16 Hz: the meter folds every 64 windows
    cuts = np.sort(np.random.default_rng(6).integers(0, x.shape[0], 40))
    for part in np.split(x, cuts):
        meter.feed(part, 16.0)
    assert np.array_equal(meter.spreads(), window_spreads(x, 16.0, 1.0))
    assert meter.length_s == x.shape[0] / 16.0
