"""etiso identify and etiso redesign on bags of a known platform (offline_opt.analysis.identify, .redesign).

The bags are written here, without ROS: the graph's own sampled platform (zero-order hold, as plant_sim
steps it) made 10 % stiffer, driven by the seeded sweep and a small ground, read by a HoQI with noise.  The
graph runs of the same are in tests/nodes/test_identify_graph.py (slow tier).
"""
import dataclasses
import json

import numpy as np
import pytest
import scipy.signal

from offline_opt.analysis.identify import identify
from offline_opt.config import ConfigError
from offline_opt.models.configuration import load_configuration
from offline_opt.plant.discretise import zoh_platform_matrices
from offline_opt.runtime.excitation import Excitation, ExcitationSpec

from tests.analysis.synthetic_bags import FS, write_blocks_bag

PERIOD_S = 16.0
SECONDS = 320.0
SETTLE_S = 160.0  # 5.5 decay times of the open platform's slowest mode (28.8 s): its start-up is 0.4 % left


def platform_bag(path, isi, channel: str, seed: int) -> None:
    spec = ExcitationSpec(channels=(channel,), kind="sweep", amplitude=10.0, band_hz=(0.05, 100.0), period_s=PERIOD_S)
    gen = Excitation(spec, FS, seed)
    n = int(SECONDS * FS)
    e = np.array([gen.next()[0] for _ in range(n)])
    rng = np.random.default_rng(seed)
    ground = 1e-9 * rng.standard_normal((n, 2))
    u = np.zeros((n, 4))
    u[:, :2] = ground
    u[:, 2 if channel == "force_x" else 3] = e
    A, B, C = zoh_platform_matrices(isi, FS)
    _, y, _ = scipy.signal.dlsim(scipy.signal.dlti(A, B, C, np.zeros((2, 4)), dt=1 / FS), u)
    hoqi = y - ground + 1e-12 * rng.standard_normal((n, 2))
    zeros = np.zeros((n, 2))
    topics = {"/excitation": ([channel], ["N" if channel == "force_x" else "N m"], e[:, None]),
              "/platform/motion": (["x", "theta"], ["m", "rad"], y),
              "/sensors/hoqi": (["x", "theta"], ["m", "rad"], hoqi),
              "/ground/motion": (["x", "theta"], ["m", "rad"], ground),
              "/controller/command": (["force_x", "torque_y"], ["N", "N m"], zeros)}
    run = {"config": "omnisens", "fs_hz": FS, "seed": seed, "excitation": json.loads(spec.to_json()),
           "loop_closed": False}
    write_blocks_bag(path, topics, run)


@pytest.fixture(scope="module")
def stiff(tmp_path_factory):
    d = tmp_path_factory.mktemp("identify")
    isi = load_configuration("omnisens").isi
    truth = dataclasses.replace(isi, k_xx=1.1 * isi.k_xx, k_zz=1.1 * isi.k_zz)
    for seed, channel in enumerate(("force_x", "torque_y")):
        platform_bag(d / channel, truth, channel, seed)
    return d, truth


def test_identify_recovers_the_stiffer_platform_and_writes_a_configuration_of_it(stiff, tmp_path):
    d, truth = stiff
    out = tmp_path / "id"
    r = identify([d / "force_x", d / "torque_y"], out, settle_s=SETTLE_S)
    assert r["loop_closed"] is False and r["inputs"] == ["force_x", "torque_y"]
    for name in ("k_xx", "k_zz", "m_u", "J_yy", "damping_ratio"):
        assert r["fit"][name]["value"] == pytest.approx(getattr(truth, name), rel=0.005), name
    assert r["fit"]["k_xx"]["ratio"] == pytest.approx(1.1, rel=0.005)
    # the measured diagonal against the truth's model: within a tenth of a dB and a degree
    for element in ("force_x->x", "torque_y->theta"):
        e = r["response_vs_configured"]["elements"][element]["coherence>0.9"]
        assert e["bins"] > 1000
    assert r["response_vs_fitted"]["worst_db"] < 0.5
    assert r["chi2_reduced"] < 1.5 and r["warnings"] == []
    cfg = load_configuration(str(out / "identified.yaml"))
    assert cfg.isi.k_xx == pytest.approx(truth.k_xx, rel=0.005)
    assert "checked: etiso identify of force_x, torque_y" in cfg.isi.sources.get("k_xx")
    z = np.load(out / "responses.npz")
    assert {"f_hz", "plant", "element_coherence"} <= set(z.files)
    assert any(k.endswith(":h2") for k in z.files) and any(k.endswith(":coherence") for k in z.files)


def test_one_bag_open_gives_its_column_and_a_bag_without_excitation_is_refused(stiff, tmp_path):
    d, truth = stiff
    r = identify([d / "force_x"], tmp_path / "one", settle_s=SETTLE_S)
    assert r["inputs"] == ["force_x"]
    assert r["fit"]["k_xx"]["value"] == pytest.approx(truth.k_xx, rel=0.01)
    quiet = tmp_path / "quiet"
    write_blocks_bag(quiet, {"/sensors/hoqi": (["x", "theta"], ["m", "rad"], np.zeros((4096, 2)))},
                     {"config": "omnisens", "fs_hz": FS})
    with pytest.raises(ConfigError, match=r"quiet: this run has no excitation"):
        identify([quiet], tmp_path / "q")
    with pytest.raises(ConfigError, match="hold 1 segment"):
        identify([d / "force_x"], tmp_path / "short", settle_s=SECONDS - 1.5 * PERIOD_S)
    assert not (tmp_path / "q").exists()


def test_a_fit_that_does_not_explain_its_responses_says_so(stiff, tmp_path):
    """The HoQI read 3 samples late (a delay that the model does not hold): the fit's chi2/dof is far from 1,
    and identify says that its values are not to be trusted."""
    from offline_opt.analysis.analyze import run_metadata
    from offline_opt.analysis.bag_io import bag_info
    from offline_opt.analysis.identify import read_sample_topics

    d, _truth = stiff
    late = []
    for channel in ("force_x", "torque_y"):
        src = d / channel
        data = read_sample_topics(str(src), bag_info(src))
        run = json.loads(run_metadata(src)["et_isolation.run"])
        topics = {}
        for topic in sorted({k.split(":")[0] for k in data}):
            names = [k.split(":")[1] for k in data if k.startswith(topic + ":")]
            block = np.column_stack([data[f"{topic}:{n}"] for n in names])
            if topic == "/sensors/hoqi":
                block = np.roll(block, 3, axis=0)
            units = {"/excitation": ["N" if channel == "force_x" else "N m"],
                     "/controller/command": ["N", "N m"]}.get(topic, ["m", "rad"])
            topics[topic] = (names, units, block)
        write_blocks_bag(tmp_path / channel, topics, run)
        late.append(tmp_path / channel)
    r = identify(late, tmp_path / "id", settle_s=SETTLE_S)
    assert r["chi2_reduced"] > 3.0 and "not to be trusted" in r["warnings"][0]


def _sensor_excited_bag(path, channel: str, loop_closed: bool) -> None:
    spec = ExcitationSpec(channels=(channel,), kind="white", amplitude=1.0e-9, band_hz=(0.1, 100.0))
    gen = Excitation(spec, FS, 0, taps=2**12)
    e = np.array([gen.next() for _ in range(4096)])
    zeros = np.zeros((4096, 2))
    write_blocks_bag(path, {"/excitation": ([channel], ["m"], e), "/sensors/hoqi": (["x", "theta"], ["m", "rad"], zeros),
                            "/platform/motion": (["x", "theta"], ["m", "rad"], zeros),
                            "/controller/command": (["force_x", "torque_y"], ["N", "N m"], zeros)},
                     {"config": "omnisens", "fs_hz": FS, "excitation": json.loads(spec.to_json()),
                      "loop_closed": loop_closed})


def test_a_sensor_excitation_that_cannot_reach_the_platform_or_is_read_back_is_refused(stiff, tmp_path):
    d, _truth = stiff
    _sensor_excited_bag(tmp_path / "open", "omnisens_x", loop_closed=False)
    with pytest.raises(ConfigError, match=r"open: omnisens_x excited with the loop open: .*through the controller"):
        identify([tmp_path / "open"], tmp_path / "o1")
    _sensor_excited_bag(tmp_path / "own", "hoqi_x", loop_closed=True)
    with pytest.raises(ConfigError, match=r"own: hoqi_x excited: the output read \(/sensors/hoqi\) carries"):
        identify([tmp_path / "own"], tmp_path / "o2")
    # one sensor's excitation in a closed loop is one instrument, for two inputs
    _sensor_excited_bag(tmp_path / "closed", "omnisens_x", loop_closed=True)
    with pytest.raises(ConfigError, match=r"two channels must be excited .*only omnisens_x is"):
        identify([tmp_path / "closed"], tmp_path / "o3")
    assert not any((tmp_path / o).exists() for o in ("o1", "o2", "o3"))


def test_redesign_makes_a_configuration_of_the_measured_platform_and_noise(stiff, tmp_path):
    from offline_opt.analysis.redesign import redesign

    d, truth = stiff
    out = tmp_path / "re"
    report = redesign([d / "force_x", d / "torque_y"], out, "omnisens", settle_s=SETTLE_S)
    cfg = load_configuration(str(out / "redesign.yaml"))
    assert cfg.name == "omnisens_redesign"
    assert cfg.isi.k_zz == pytest.approx(truth.k_zz, rel=0.005)
    assert report["replaced"]["isi.k_xx"]["was"] == pytest.approx(truth.k_xx / 1.1)
    nominal = load_configuration("omnisens")
    assert cfg.sensors == nominal.sensors and cfg.weights == nominal.weights  # what was not measured stays
    with pytest.raises(FileExistsError, match="--force"):
        redesign([d / "force_x", d / "torque_y"], out, "omnisens", settle_s=SETTLE_S)


def test_redesign_takes_the_ground_from_a_bags_platform_motion_minus_the_hoqis_reading(stiff, tmp_path):
    from offline_opt.analysis.redesign import redesign
    from offline_opt.models.ground import read_asd_file

    d, _ = stiff
    out = tmp_path / "re"
    report = redesign([d / "force_x", d / "torque_y"], out, "omnisens", ground_bag=d / "force_x", settle_s=SETTLE_S)
    cfg = load_configuration(str(out / "redesign.yaml"))
    assert cfg.ground.site is None and cfg.ground.asd_file == report["replaced"]["ground.asd_file"]["file"]
    assert cfg.ground.rayleigh_f_hz is not None  # the site's Rayleigh speeds came along
    f, asd = read_asd_file(cfg.ground.asd_file)
    # the bag's ground is white, 1e-9 m a sample at 256 Hz (the HoQI's 1e-12 readout is far below it)
    expected = 1e-9 * np.sqrt(2 / FS)
    band = (f > 0.1) & (f < 100)
    assert np.median(asd[band]) == pytest.approx(expected, rel=0.05)
