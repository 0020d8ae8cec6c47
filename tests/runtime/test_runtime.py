"""The maths behind the nodes, without ROS: noise generation, the sampled plant, filters and the controller core."""
import json

import numpy as np
import pytest
import scipy.signal

from offline_opt.runtime.colored_noise import ColoredNoise
from offline_opt.config import ConfigError
from offline_opt.models.configuration import load_configuration
from offline_opt.runtime.controller_core import ControllerCore
from offline_opt.runtime.filter_file import FILTER_ORDER, MAX_SECTIONS, load_filters
from offline_opt.runtime.sos import SosFilter
from offline_opt.models.emulation import model_ground
from offline_opt.models.noise_models import NoiseModels
from offline_opt.plant.discretise import sampled_platform
from offline_opt.analysis.welch_expected import expected_welch_psd

FS = 1024.0


def band_errors_db(x, fs, model, nperseg=2**15, min_averages=50, expected=False):
    """Welch ASD against the model in 1/6-decade bands with >= min_averages effective averages.

    Effective averages = Welch averages x independent bins in the band, counting
    half the bins: adjacent bins of a Hann-windowed periodogram are correlated,
    so bins x averages alone overstates the averaging about twofold.
    """
    f, p = scipy.signal.welch(x, fs=fs, nperseg=nperseg, detrend="linear")
    n_avg = (x.size - nperseg // 2) // (nperseg // 2)
    edges = 10 ** np.arange(np.log10(f[1]), np.log10(fs / 2), 1 / 6)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (f >= lo) & (f < hi)
        if 0.5 * sel.sum() * n_avg >= min_averages:
            ref = (expected_welch_psd(lambda g: model(g) ** 2, fs, nperseg, f[sel]) if expected
                   else model(f[sel]) ** 2)
            out.append((np.sqrt(lo * hi), 10 * np.log10(np.mean(p[sel]) / np.mean(ref)), 0.5 * sel.sum() * n_avg))
    return np.array(out)


def _ground(seed, seconds=600):
    src = model_ground(load_configuration("omnisens"), FS, seed=seed)
    return np.array([src.next() for _ in range(int(seconds * FS))])


@pytest.mark.parametrize("loop", ["x", "theta"])
def test_ground_playback_series_matches_the_model_within_1_db(loop):
    """Issue 4: Welch ASD within +-1 dB of the model in every 1/6-decade band with >= 50 effective averages.

    600 s at the default seed (0), 32 s segments: bands from 0.26 Hz to Nyquist.
    Other seeds reach 1.2 dB in a band or two near the microseism (see the next test for the bias).
    """
    models = NoiseModels(load_configuration("omnisens"))
    xs = _ground(seed=0)
    err = band_errors_db(xs[:, 0 if loop == "x" else 1], FS, lambda f: models.ground(loop, f))
    assert err.shape[0] >= 18 and err[0, 0] < 0.3
    assert np.max(np.abs(err[:, 1])) < 1.0, err


def test_ground_playback_is_unbiased_over_seeds():
    """Over four seeds, each band's mean error is within 4 standard errors of zero.

    The standard error of a band's dB error is 10/ln(10)/sqrt(averages) per seed,
    against the model's expected Welch estimate (offline_opt.analysis.welch_expected).
    """
    models = NoiseModels(load_configuration("omnisens"))
    errs, n_eff = [], None
    for seed in range(4):
        xs = _ground(seed)
        bands = [band_errors_db(xs[:, i], FS, lambda f, lp=lp: models.ground(lp, f), expected=True)
                 for i, lp in enumerate(("x", "theta"))]
        errs.append([b[:, 1] for b in bands])
        n_eff = np.array([b[:, 2] for b in bands])
    mean = np.mean(np.array(errs), axis=0)
    stderr = 10 / np.log(10) / np.sqrt(4 * n_eff)
    assert np.max(np.abs(mean) / stderr) < 4.0


def test_colored_noise_is_seeded_and_streams():
    a = ColoredNoise(lambda f: 1e-9 / (1 + f), FS, seed=[1, 2], taps=2**12)
    b = ColoredNoise(lambda f: 1e-9 / (1 + f), FS, seed=[1, 2], taps=2**12)
    first = a.take(10000)
    assert np.array_equal(first, np.array([b.next() for _ in range(10000)]))
    c = ColoredNoise(lambda f: 1e-9 / (1 + f), FS, seed=[1, 3], taps=2**12)
    assert not np.array_equal(first, c.take(10000))


def test_sampled_platform_matches_the_continuous_response():
    """ZOH is exact at the samples: the sampled response equals the continuous one times the hold's e^{-sT/2} sinc."""
    from offline_opt.models.isi import IsiModel

    cfg = load_configuration("omnisens")
    plat = sampled_platform(cfg.isi, FS)
    cont = IsiModel(cfg.isi).actuator_to_platform()
    for f in (0.1, 1.0, 3.0):
        z = np.exp(2j * np.pi * f / FS)
        hd = plat.C @ np.linalg.solve(z * np.eye(4) - plat.A, plat.B[:, 2:])
        hc = cont.freqresp([f])[:, :, 0]
        hold = np.sinc(f / FS) * np.exp(-1j * np.pi * f / FS)
        assert np.allclose(hd, hc * hold, rtol=1e-3, atol=1e-3 * np.abs(hc).max())


def test_sos_filter_equals_scipy():
    sos = scipy.signal.butter(4, 10.0, fs=FS, output="sos")
    x = np.random.default_rng(0).standard_normal(500)
    f = SosFilter(sos)
    assert np.allclose([f.step(v) for v in x], scipy.signal.sosfilt(sos, x), rtol=1e-12, atol=1e-15)


def _unity_core(**kw):
    unity = np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
    core = ControllerCore({n: unity for n in FILTER_ORDER}, fs=FS, **kw)
    core.activate()
    return core


def test_controller_interconnection_signs():
    """u2 = K_theta(theta_disp + H_theta(theta_in - theta_disp)); torque = -u2: with unit filters, -theta_in."""
    core = _unity_core(ramp_s=0.0)
    force, torque = core.update((1.0, 2.0, 3.0, 4.0))
    assert (force, torque) == (-3.0, -4.0)


def test_controller_ramps_in_and_clips():
    core = _unity_core(ramp_s=4 / FS, force_limit_n=2.5, torque_limit_nm=10.0)
    out = [core.update((0.0, 0.0, 4.0, 0.0))[0] for _ in range(6)]
    assert out[:4] == [-1.0, -2.0, -2.5, -2.5] and out[4:] == [-2.5, -2.5]
    assert core.counters.saturations == 4 and core.state == "active"


def test_controller_bad_samples_hold_then_safe_then_ramp_back():
    core = _unity_core(ramp_s=2 / FS, stale_limit=3)
    core.update((0.0, 0.0, 1.0, 1.0))
    last = core.update((0.0, 0.0, 1.0, 1.0))
    assert core.update((np.nan, 0.0, 1.0, 1.0)) == last  # held
    assert core.update(None) == last
    assert core.update((0.0, np.inf, 1.0, 1.0)) == (0.0, 0.0) and core.state == "safe"
    assert core.counters.nonfinite_inputs == 2 and core.counters.missing_inputs == 1 and core.counters.safe_entries == 1
    assert core.update((0.0, 0.0, 1.0, 1.0)) == (-0.5, -0.5) and core.state == "ramping"
    assert core.update((0.0, 0.0, 1.0, 1.0)) == (-1.0, -1.0) and core.state == "active"


def _doc(**override):
    doc = {"format": "et-isolation filters v1", "fs_hz": FS,
           "filters": {n: {"sos": [[1.0, 0.0, 0.0, 1.0, -0.5, 0.0]]} for n in FILTER_ORDER}}
    doc.update(override)
    return doc


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.update(fs_hz=2048.0), "fs_hz"),
    (lambda d: d.update(format="other"), "format"),
    (lambda d: d["filters"].pop("K_x"), "filters.K_x.sos: missing"),
    (lambda d: d["filters"]["H_x"].update(sos=[[1.0, 0.0, 0.0, 1.0, -2.5, 1.5]]), "unstable section"),
    (lambda d: d["filters"]["H_x"].update(sos=[[1.0, 0.0]]), "rows of 6"),
    (lambda d: d["filters"]["K_theta"].update(sos=[[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]] * (MAX_SECTIONS + 1)), "cap"),
    (lambda d: d["filters"]["K_theta"].update(sos=[["a", 0, 0, 1, 0, 0]]), "not a list of numbers"),
    (lambda d: d.update(engagement={"max_ramp_s": -1.0}), "engagement.max_ramp_s"),
    (lambda d: d.update(engagement={"max_ramp_s": "fast"}), "engagement.max_ramp_s"),
])
def test_filter_file_errors_name_the_key(tmp_path, mutate, message):
    doc = _doc()
    mutate(doc)
    path = tmp_path / "filters.json"
    path.write_text(json.dumps(doc).replace("Infinity", "1e999"))
    with pytest.raises(ConfigError, match=message) as exc:
        load_filters(path, FS)
    assert str(path) in str(exc.value)


def test_filter_file_rejects_non_finite_and_oversized(tmp_path):
    path = tmp_path / "filters.json"
    path.write_text(json.dumps(_doc()).replace("-0.5", "NaN"))
    with pytest.raises(ConfigError, match="NaN is not JSON"):
        load_filters(path, FS)
    path.write_text(json.dumps(_doc()).replace("-0.5", "1e999"))  # valid JSON, an infinite number
    with pytest.raises(ConfigError, match="non-finite"):
        load_filters(path, FS)
    path.write_text(" " * (5 * 1024 * 1024))
    with pytest.raises(ConfigError, match="bytes"):
        load_filters(path, FS)


def test_miniseed_ground_source_gives_displacement(obspy_data):
    """IU.ANMO (obspy's test data, with its response): displacement in metres at the node rate."""
    from offline_opt.models.ground_records import miniseed_displacement

    seed = obspy_data / "IUANMO.seed"
    x = miniseed_displacement(seed, str(obspy_data / "IUANMO.xml"), fs=4.0, max_s=3600.0)
    assert x.size == pytest.approx(4 * 3600, abs=8)
    rms = np.std(x)
    assert np.all(np.isfinite(x)) and 1e-9 < rms < 1e-3  # a quiet station's ground: micrometres, not counts


def test_miniseed_errors_name_the_file(tmp_path):
    from offline_opt.models.ground_records import miniseed_displacement

    bad = tmp_path / "x.mseed"
    bad.write_bytes(b"nope" * 100)
    with pytest.raises(ConfigError, match="x.mseed: not a readable MiniSEED file"):
        miniseed_displacement(bad, "", 4.0)


def test_sections_to_state_space_keep_the_slow_poles():
    """A cascade realisation follows sosfreqz where one polynomial does not (poles crowding near z = 1)."""
    from offline_opt.plant.sampled_graph import sos_to_ss

    z = np.exp(-2 * np.pi * np.array([1e-3, 2e-3, 0.05, 0.07, 3.0, 40.0]) / FS)
    sos = scipy.signal.zpk2sos(z * 0.999, z, 1.0)
    A, B, C, D = sos_to_ss(sos)
    f = np.array([1e-3, 0.1, 10.0])
    zz = np.exp(2j * np.pi * f / FS)
    h = np.array([(C @ np.linalg.solve(x * np.eye(A.shape[0]) - A, B) + D).item() for x in zz])
    assert np.allclose(h, scipy.signal.sosfreqz(sos, worN=f, fs=FS)[1], rtol=1e-5)
    assert np.allclose(np.sort(np.abs(np.linalg.eigvals(A))), np.sort(np.abs(z)), rtol=1e-12)
