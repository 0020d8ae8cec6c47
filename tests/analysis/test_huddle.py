"""etiso huddle on a bag of three sensors of known noise, the file it writes named by a configuration, and the
bags it refuses (offline_opt.analysis.huddle)."""
import json

import numpy as np
import pytest
import yaml

from offline_opt.analysis.huddle import huddle
from offline_opt.models.noise_files import read_noise_file
from offline_opt.config import ConfigError
from offline_opt.models.configuration import CONFIG_DIR, load_configuration
from offline_opt.models.noise_models import NoiseModels
from offline_opt.models.sources import source
from offline_opt.runtime.colored_noise import ColoredNoise

from tests.analysis.synthetic_bags import FS, write_blocks_bag


@pytest.fixture(scope="module")
def t360_huddle_bag(tmp_path_factory):
    """Three T360s of the configured self-noise, under a common motion ten times their noise at 1 Hz."""
    d = tmp_path_factory.mktemp("huddle")
    cfg = load_configuration("brs_t360")
    models = NoiseModels(cfg)
    noise = lambda f: source("inertial_x").asd(models, f)  # noqa: E731
    n = int(1024 * FS)
    common = ColoredNoise(lambda f: 10 * noise(np.full_like(f, 1.0)) * np.ones_like(f), FS, 7, taps=2**14).take(n)
    series = [common + ColoredNoise(noise, FS, 100 + i, taps=2**14).take(n) for i in range(3)]
    topics = {f"/huddle/t360_{i}": (["x"], ["m"], s[:, None]) for i, s in enumerate(series)}
    write_blocks_bag(d / "bag", topics, {"config": "brs_t360", "fs_hz": FS, "huddle": "t360"})
    return d / "bag"


def test_each_sensors_noise_is_found_within_a_db_and_written_as_a_file_a_configuration_names(t360_huddle_bag,
                                                                                               tmp_path):
    out = tmp_path / "h"
    summary = huddle(t360_huddle_bag, out, segment_s=16.0, band_hz=(1.0, 100.0))
    inst = summary["channels"]["x"]["instruments"]
    assert len(inst) == 3
    for i in inst:
        assert i["bands_resolved"] == 12 and i["worst_db"] < 1.0, i
    f, asd = read_noise_file(out / "noise_inertial_x.json")
    models = NoiseModels(load_configuration("brs_t360"))
    model = source("inertial_x").asd(models, f)
    assert np.all(np.abs(20 * np.log10(asd / model)) < 1.0)
    # a configuration names it: the graph's source and the design's fit then follow the measurement
    data = yaml.safe_load((CONFIG_DIR / "brs_t360.yaml").read_text())
    doubled = tmp_path / "doubled.json"
    doubled.write_text(json.dumps({"freq_hz": f.tolist(), "asd": (2 * asd).tolist()}))
    data["sensors"]["noise_files"] = {"inertial_x": str(doubled)}
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    measured = NoiseModels(load_configuration(str(tmp_path / "cfg.yaml")))
    probe = np.array([0.01, 3.0, 50.0, 200.0])  # beyond the table (below 1 Hz, above 100 Hz) and within it
    ratio = source("inertial_x").asd(measured, probe) / source("inertial_x").asd(models, probe)
    assert ratio == pytest.approx(2 * np.array([asd[0] / model[0], 1.0, 1.0, asd[-1] / model[-1]]), rel=0.15)


def test_a_bag_with_one_sensor_or_without_a_huddle_is_refused(tmp_path, t360_huddle_bag):
    one = {"/huddle/t360_0": (["x"], ["m"], np.zeros((2048, 1)))}
    write_blocks_bag(tmp_path / "one", one, {"config": "brs_t360", "fs_hz": FS, "huddle": "t360"})
    with pytest.raises(ConfigError, match=r"needs three t360 sensors; the bag has 1 \(/huddle/t360_0\)"):
        huddle(tmp_path / "one", tmp_path / "o1")
    write_blocks_bag(tmp_path / "none", {"/sensors/t360": (["x"], ["m"], np.zeros((2048, 1)))},
                     {"config": "brs_t360", "fs_hz": FS})
    with pytest.raises(ConfigError, match="has no huddle"):
        huddle(tmp_path / "none", tmp_path / "o2")
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o2").exists()
    huddle(t360_huddle_bag, tmp_path / "o3", segment_s=16.0)
    with pytest.raises(FileExistsError, match="--force"):
        huddle(t360_huddle_bag, tmp_path / "o3", segment_s=16.0)


def test_a_configuration_naming_a_missing_noise_file_is_refused_by_key(tmp_path):
    data = yaml.safe_load((CONFIG_DIR / "brs_t360.yaml").read_text())
    data["sensors"]["noise_files"] = {"inertial_x": "nowhere.json"}
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ConfigError, match="sensors.noise_files.inertial_x: cannot read"):
        load_configuration(str(tmp_path / "cfg.yaml"))


def test_a_band_that_scatters_more_than_its_mean_is_not_resolved_and_one_that_does_not_is():
    from offline_opt.analysis.huddle import band_means

    rng = np.random.default_rng(3)
    f = np.linspace(1.0, 2.0, 41)
    edges = np.array([1.0, 1.5, 2.0 + 1e-9])
    tight = 1e-20 * (1 + 0.1 * rng.standard_normal(f.size))
    loose = 1e-20 * (0.2 + 3.0 * rng.standard_normal(f.size))  # the three-channel method far below the common
    means = band_means(f, np.where(f < 1.5, tight, loose), edges)
    assert means[0] == pytest.approx(1e-20, rel=0.1) and np.isnan(means[1])
    assert np.all(np.isnan(band_means(f[:2], tight[:2], np.array([1.0, 1.5]))))  # two bins: not judged
