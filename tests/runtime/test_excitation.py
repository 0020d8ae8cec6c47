"""The seeded excitation (offline_opt.runtime.excitation): its RMS, band, periodicity, seeding and refusals."""
import numpy as np
import pytest
import scipy.signal

from offline_opt.errors import ConfigError
from offline_opt.runtime.excitation import Excitation, ExcitationSpec

FS = 256.0


def samples(spec, n, seed=0):
    gen = Excitation(spec, FS, seed, taps=2**12)
    return np.array([gen.next() for _ in range(n)])


def test_white_has_its_rms_its_flat_band_and_nothing_outside_and_two_channels_are_uncorrelated():
    spec = ExcitationSpec(channels=("force_x", "torque_y"), kind="white", amplitude=3.0, band_hz=(2.0, 40.0))
    x = samples(spec, 2**17)
    assert np.std(x, axis=0) == pytest.approx([3.0, 3.0], rel=0.03)
    f, p = scipy.signal.welch(x[:, 0], fs=FS, nperseg=1024)
    level = 3.0**2 / (40.0 - 2.0)
    inside = (f > 4.0) & (f < 38.0)
    assert np.median(p[inside]) == pytest.approx(level, rel=0.05)
    assert np.max(p[(f > 50.0)]) < 1e-3 * level and np.max(p[(f > 0.4) & (f < 1.0)]) < 1e-3 * level
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 0.02
    assert np.array_equal(x, samples(spec, 2**17))  # same seed, same excitation
    assert not np.array_equal(x[:100], samples(spec, 100, seed=1))


def test_a_sweep_repeats_exactly_every_period_with_its_rms_over_its_band():
    spec = ExcitationSpec(channels=("torque_y",), kind="sweep", amplitude=2.0, band_hz=(1.0, 50.0), period_s=8.0)
    x = samples(spec, 3 * 2048)[:, 0]
    assert np.array_equal(x[:2048], x[2048:4096])
    assert np.sqrt(np.mean(x[:2048] ** 2)) == pytest.approx(2.0, rel=0.02)
    spectrum = np.abs(np.fft.rfft(x[:2048])) ** 2
    f = np.fft.rfftfreq(2048, 1 / FS)
    assert spectrum[(f > 2.0) & (f < 45.0)].min() > 1e-3 * spectrum.max()  # every bin of the band is excited
    assert spectrum[f > 80.0].max() < 1e-3 * spectrum.max()


@pytest.mark.parametrize("kwargs, match", [
    (dict(channels=("force_z",)), "force_z: not an excitable channel"),
    (dict(channels=()), "no channel"),
    (dict(channels=("force_x",), band_hz=(10.0, 200.0)), "f_hi <= fs/2"),
    (dict(channels=("force_x",), amplitude=-1.0), "amplitude"),
    (dict(channels=("force_x", "torque_y"), kind="sweep", band_hz=(1.0, 50.0)), "one channel a run"),
    (dict(channels=("force_x",), kind="sweep", band_hz=(1.0, 50.0), period_s=0.001), "whole number of samples"),
    (dict(channels=("force_x",), kind="chirp"), "white or sweep"),
])
def test_what_cannot_be_generated_is_refused_by_name(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        ExcitationSpec(**kwargs).validate(FS)


def test_the_spec_travels_as_json():
    spec = ExcitationSpec(channels=("force_x",), kind="sweep", amplitude=5.0, band_hz=(0.1, 100.0), period_s=32.0)
    assert ExcitationSpec.from_json(spec.to_json()) == spec
    assert ExcitationSpec.from_json("") is None


def test_a_subset_of_the_channels_is_the_same_streams_as_the_whole():
    """The sensor node generates its own channel (omnisens_x) and the plant all of them: the values agree, so
    what /excitation records is what the sensor added."""
    spec = ExcitationSpec(channels=("torque_y", "omnisens_x"), kind="white", amplitude=1.0e-9, band_hz=(1.0, 50.0))
    whole = samples(spec, 3000)
    mine = Excitation(spec, FS, 0, taps=2**12, channels=("omnisens_x",))
    assert np.array_equal(whole[:, 1], [mine.next()[0] for _ in range(3000)])
    late = Excitation(spec, FS, 0, taps=2**12, channels=("omnisens_x",))
    late.skip_to(2000)  # a node that starts at sample 2000 goes on with the same stream
    assert np.array_equal(whole[2000:, 1], [late.next()[0] for _ in range(1000)])
    assert spec.actuator_channels() == ("torque_y",) and spec.sensor_channels() == ("omnisens_x",)
    assert spec.units() == ("N m", "m")


def test_a_sensor_channel_of_an_instrument_the_run_does_not_carry_is_refused():
    spec = ExcitationSpec(channels=("brs_theta",), amplitude=1.0e-9, band_hz=(1.0, 50.0))
    with pytest.raises(ConfigError, match="brs_theta: this run has no such sensor .*hoqi, omnisens"):
        spec.validate(FS, sensors=("hoqi", "omnisens"))
    spec.validate(FS, sensors=("hoqi", "t360", "brs"))


def test_each_channel_may_have_its_own_rms_and_the_count_must_match():
    spec = ExcitationSpec(channels=("force_x", "omnisens_x"), kind="white", amplitude=(3.0, 2.0e-9),
                          band_hz=(1.0, 50.0))
    x = samples(spec, 2**15)
    assert np.std(x, axis=0) == pytest.approx([3.0, 2.0e-9], rel=0.05)
    assert ExcitationSpec.from_json(spec.to_json()) == spec
    with pytest.raises(ConfigError, match="one RMS for all channels or one a channel"):
        ExcitationSpec(channels=("force_x",), amplitude=(1.0, 2.0), band_hz=(1.0, 50.0)).validate(FS)
    with pytest.raises(ConfigError, match="finite RMS > 0"):
        ExcitationSpec(channels=("force_x", "torque_y"), amplitude=(1.0, -2.0), band_hz=(1.0, 50.0)).validate(FS)
