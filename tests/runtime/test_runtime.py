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
from offline_opt.analysis.welch_expected import WelchKernel
from tests.scipy_controller import reference_commands

FS = 1024.0


def band_errors_db(x, fs, model, nperseg=2**15, min_averages=50, expected=False, cache=None):
    """Welch ASD against the model in 1/6-decade bands with >= min_averages effective averages.

    Effective averages = Welch averages x independent bins in the band, counting
    half the bins: adjacent bins of a Hann-windowed periodogram are correlated,
    so bins x averages alone overstates the averaging about twofold.  With ``expected``, the model is the
    expected Welch estimate (offline_opt.analysis.welch_expected.WelchKernel: the model evaluated once on
    the kernel's grid, kept in ``cache`` for the other series of one model).
    """
    f, p = scipy.signal.welch(x, fs=fs, nperseg=nperseg, detrend="linear")
    n_avg = (x.size - nperseg // 2) // (nperseg // 2)
    edges = 10 ** np.arange(np.log10(f[1]), np.log10(fs / 2), 1 / 6)
    if expected:
        cache = {} if cache is None else cache
        if "kernel" not in cache:
            cache["kernel"] = kernel = WelchKernel(fs, nperseg, f_max_hz=fs / 2)
            cache["psd"] = np.asarray(model(kernel.grid_hz), float) ** 2
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (f >= lo) & (f < hi)
        if 0.5 * sel.sum() * n_avg >= min_averages:
            ref = cache["kernel"].expected(cache["psd"], f[sel])[0] if expected else model(f[sel]) ** 2
            out.append((np.sqrt(lo * hi), 10 * np.log10(np.mean(p[sel]) / np.mean(ref)), 0.5 * sel.sum() * n_avg))
    return np.array(out)


def _ground(seed, seconds=600):
    src = model_ground(load_configuration("omnisens"), FS, seed=seed)
    return np.array([src.next() for _ in range(int(seconds * FS))])


#: The expected Welch estimates' kernel and model per loop, shared by the tests of one model.
_EXPECTED: dict = {"x": {}, "theta": {}}

#: Bands further than this many standard errors from the expected estimate fail.  |Z| > 4.5 has probability
#: 7e-6 per band: over the ~20 bands of a test that is one false failure in some 7000 runs, for any seed.
Z_LIMIT = 4.5


def band_z_scores(err):
    """Each band's dB error in standard errors: a band of n effective averages (chi-squared, 2n degrees of
    freedom) has a dB standard error of 10/ln(10)/sqrt(n) (Bendat & Piersol, Random Data, 4th ed., 8.5.4)."""
    return err[:, 1] / (10 / np.log(10) / np.sqrt(err[:, 2]))


@pytest.mark.parametrize("loop", ["x", "theta"])
def test_ground_playback_series_matches_the_model(loop):
    """Issue 4: the Welch PSD of the playback series against the model's expected Welch estimate, in every
    1/6-decade band with >= 50 effective averages, within Z_LIMIT of its own standard error.

    600 s at seed 0, 32 s segments: bands from 0.26 Hz to Nyquist.  The tolerance is the statistics', not a
    seed's: the same series 1 dB too high (a scale error of 12 %) fails in the bands with many averages.
    """
    models = NoiseModels(load_configuration("omnisens"))
    xs = _ground(seed=0)[:, 0 if loop == "x" else 1]
    model = lambda f: models.ground(loop, f)  # noqa: E731
    err = band_errors_db(xs, FS, model, expected=True, cache=_EXPECTED[loop])
    assert err.shape[0] >= 18 and err[0, 0] < 0.3
    assert np.max(np.abs(band_z_scores(err))) < Z_LIMIT, err
    scaled = err + [0.0, 1.0, 0.0]  # the series times 10^(1/20): every band's PSD 1 dB up
    assert np.max(np.abs(band_z_scores(scaled))) > Z_LIMIT


def test_ground_playback_is_unbiased_over_seeds():
    """Over four seeds, each band's mean error is within 4 standard errors of zero.

    The standard error of a band's dB error is 10/ln(10)/sqrt(averages) per seed,
    against the model's expected Welch estimate (offline_opt.analysis.welch_expected).
    """
    models = NoiseModels(load_configuration("omnisens"))
    errs, n_eff, caches = [], None, (_EXPECTED["x"], _EXPECTED["theta"])
    for seed in range(4):
        xs = _ground(seed)
        bands = [band_errors_db(xs[:, i], FS, lambda f, lp=lp: models.ground(lp, f), expected=True, cache=caches[i])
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


def _stateful_core(**kw):
    """A core whose four filters hold state (a first-order low-pass each, different poles): y[n] = b x[n] + a y[n-1]."""
    sos = {n: np.array([[1.0 - a, 0.0, 0.0, 1.0, -a, 0.0]]) for n, a in zip(FILTER_ORDER, (0.9, 0.8, 0.7, 0.6))}
    core = ControllerCore(sos, fs=FS, **kw)
    core.activate()
    return core, sos


def test_controller_equals_scipy_sosfilt_with_calibration_tilt_subtraction_and_actuation_matrix():
    """The same against a core with every option that changes the arithmetic: a calibration other than 1 on
    each input, the tilt subtraction's own sections and a full actuation matrix."""
    from offline_opt.runtime.filter_file import Structure

    sos = {n: np.array([[1.0 - a, 0.0, 0.0, 1.0, -a, 0.0]]) for n, a in zip(FILTER_ORDER, (0.9, 0.8, 0.7, 0.6))}
    tilt = np.array([[0.3, 0.1, 0.0, 1.0, -0.5, 0.0]])
    actuation, calibration = ((1.0, 0.2), (-0.1, 1.5)), (2.0, 3.0, 0.5, -4.0)
    core = ControllerCore(sos, fs=FS, ramp_s=0.0, calibration=calibration,
                          structure=Structure(actuation=actuation, tilt_sos=tilt))
    core.activate()
    samples = np.random.default_rng(5).standard_normal((300, 4))
    got = np.array([core.update(tuple(v)) for v in samples])
    ref = reference_commands(sos, samples, calibration, tilt, actuation)
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-15)
    assert not np.allclose(got, reference_commands(sos, samples, tilt_sos=tilt, actuation=actuation), rtol=1e-3)


def test_the_safe_state_forgets_the_filters_state():
    """After a safe-state entry the filters restart from rest: once the ramp is over, the commands are those
    of a controller that has only ever seen the samples after the fault (scipy, from rest), not of one that
    remembers the samples before it.  Unity sections (no state) could not show this."""
    core, sos = _stateful_core(ramp_s=0.0, stale_limit=2)
    rng = np.random.default_rng(4)
    before, after = rng.standard_normal((50, 4)) + 5.0, rng.standard_normal((40, 4))
    for v in before:
        core.update(tuple(v))
    for _ in range(2):
        core.update(None)
    assert core.state == "safe" and core.counters.safe_entries == 1
    got = np.array([core.update(tuple(v)) for v in after])
    ref = reference_commands(sos, after)
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-15)
    # and it is not what a controller that kept its state would give
    kept = reference_commands(sos, np.vstack([before, after]))[-len(after):]
    assert not np.allclose(got, kept, rtol=1e-3)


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
