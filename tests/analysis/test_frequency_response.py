"""The estimators against known filters driven by known excitations (offline_opt.analysis.frequency_response).

Analytic references (Bendat and Piersol, *Random Data*, 4th ed., Sec. 9.2): with noise n of PSD S_nn on the
output only, H1 = H, H2 = H (1 + S_nn / (|H|^2 S_xx)) and the coherence is 1 / (1 + S_nn / (|H|^2 S_xx)).
"""
import numpy as np
import pytest
import scipy.signal

from offline_opt.analysis.frequency_response import (Estimator, cross_spectra, joint_input_output, random_error,
                                                     siso_response)

FS = 64.0
PERIOD = 1024


def multisine(periods: int, seed: int) -> np.ndarray:
    """A periodic excitation with every bin of the period excited at one amplitude (random phases)."""
    rng = np.random.default_rng(seed)
    spectrum = np.exp(2j * np.pi * rng.random(PERIOD // 2 + 1))
    spectrum[0] = spectrum[-1] = 0.0
    one = np.fft.irfft(spectrum, PERIOD)
    return np.tile(one / one.std(), periods)


def test_h1_and_h2_of_a_known_filter_with_output_noise_match_the_analytic_bias():
    b, a = scipy.signal.butter(2, 4.0, fs=FS)  # a known filter, settled after one period
    x = multisine(40, seed=1)
    clean = scipy.signal.lfilter(b, a, x)
    noise_level = 0.05
    y = clean + noise_level * np.random.default_rng(2).standard_normal(x.size)
    est = siso_response(x, y, FS, Estimator.periodic(PERIOD, settle=1))
    assert est.averages == 39
    f = est.f_hz[1:PERIOD // 4]
    _, h = scipy.signal.freqz(b, a, worN=f, fs=FS)
    sxx = np.mean(x**2) / (FS / 2)  # the multisine's one-sided PSD, flat: its variance over fs/2
    snn = 2 * noise_level**2 / FS
    expected_coherence = 1 / (1 + snn / (np.abs(h) ** 2 * sxx))
    h1, h2, coh = est.h1[1:PERIOD // 4], est.h2[1:PERIOD // 4], est.coherence[1:PERIOD // 4]
    sigma = random_error(expected_coherence, est.averages)
    # H1 unbiased: within 4 sigma of H at every bin (and the error's scale is the stated one)
    assert np.all(np.abs(h1 / h - 1) < 4 * sigma + 1e-12)
    assert 0.3 < np.median(np.abs(h1 / h - 1) / sigma) < 1.5
    # H2 biased up by the noise-to-signal ratio, on average over the band where it is large
    bias = np.abs(h2 / h) - 1
    lost = (1 - expected_coherence) / expected_coherence
    strong = lost > 0.05
    assert strong.sum() > 20
    assert np.median(bias[strong] / lost[strong]) == pytest.approx(1.0, abs=0.15)
    assert np.median(coh[strong] / expected_coherence[strong]) == pytest.approx(1.0, abs=0.05)


def test_the_periodic_estimator_is_exact_without_noise_and_welch_is_not_at_a_sharp_resonance():
    # a Q-100 resonance at 4 Hz: its half-power bandwidth (0.04 Hz) is narrower than a bin (0.0625 Hz)
    w0, q = 2 * np.pi * 4.0, 100.0
    b, a = scipy.signal.bilinear([w0**2], [1.0, w0 / q, w0**2], fs=FS)
    x = multisine(24, seed=3)
    y = scipy.signal.lfilter(b, a, x)
    settle = 16  # the mode decays as exp(-t w0 / 2q): 16 periods are 256 s, 32 decay times
    exact = siso_response(x, y, FS, Estimator.periodic(PERIOD, settle))
    f = exact.f_hz[1:PERIOD // 2]
    _, h = scipy.signal.freqz(b, a, worN=f, fs=FS)
    assert np.max(np.abs(exact.h1[1:PERIOD // 2] / h - 1)) < 1e-7
    rng = np.random.default_rng(4)
    xr = rng.standard_normal(24 * PERIOD)
    welch = siso_response(xr, scipy.signal.lfilter(b, a, xr), FS, Estimator.welch(PERIOD))
    near = (f > 3.5) & (f < 4.5)
    assert np.max(np.abs(20 * np.log10(np.abs(welch.h1[1:PERIOD // 2][near] / h[near])))) > 1.0  # its bias, stated


def closed_loop(r, d, pb, pa, gain):
    """u = r - gain z^-1 y, y = P u + d with P = pb / pa (in z^-1): solved by filtering, sample-exact."""
    den = np.concatenate([pa, [0.0]])
    den[1:] += gain * pb  # pa + gain z^-1 pb
    y = scipy.signal.lfilter(np.concatenate([pb, [0.0]]), den, r) + scipy.signal.lfilter(
        np.concatenate([pa, [0.0]]), den, d)
    u = r - gain * np.concatenate([[0.0], y[:-1]])
    return u, y


def test_the_joint_input_output_method_finds_the_plant_inside_a_feedback_loop_where_h1_does_not():
    # y = P u + d, u = r - k y: u is correlated with d, so H1 from u to y is biased; S_ry / S_ru is not:
    # its error is random, and falls as 1 / sqrt(averages), while H1's stays
    pb, pa = scipy.signal.butter(2, 6.0, fs=FS)
    errors = {}
    for periods in (40, 640):
        rng = np.random.default_rng(5)
        r = multisine(periods, seed=6)
        d = scipy.signal.lfilter(*scipy.signal.butter(1, 1.0, fs=FS), 0.3 * rng.standard_normal(r.size))
        u, y = closed_loop(r, d, pb, pa, gain=2.0)
        est = Estimator.periodic(PERIOD, settle=2)
        spectra = cross_spectra(r, u, y, FS, est)
        plant, rank, sigma = joint_input_output([spectra])
        band = (spectra.f_hz > 0.2) & (spectra.f_hz < 3.0)
        _, h = scipy.signal.freqz(pb, pa, worN=spectra.f_hz[band], fs=FS)
        assert np.all(rank[band] == 1)
        direct = siso_response(u, y, FS, est)
        errors[periods] = (np.median(np.abs(plant[band, 0, 0] / h - 1)), np.median(np.abs(direct.h1[band] / h - 1)))
        # the stated random error is the observed one's scale (a complex error of sigma in each part: its
        # magnitude's median is sigma sqrt(2 ln 2) = 1.18 sigma)
        observed = np.abs(plant[band, 0, 0] / h - 1) / sigma[band, 0, 0]
        assert 0.8 < np.median(observed) < 1.6, np.median(observed)
    (jio_short, h1_short), (jio_long, h1_long) = errors[40], errors[640]
    assert jio_long < 0.02 and jio_long / jio_short == pytest.approx(0.25, abs=0.1)  # sqrt(38 / 638)
    assert h1_long > 0.1 and h1_long / h1_short > 0.8  # the open-loop estimator is fooled by the loop


def test_two_records_that_each_excite_one_input_give_the_whole_two_by_two_plant():
    rng = np.random.default_rng(7)
    n = 40 * PERIOD
    filters = [[scipy.signal.butter(1, fc, fs=FS) for fc in row] for row in ((2.0, 5.0), (3.0, 8.0))]

    def plant_out(u):
        return np.column_stack([sum(scipy.signal.lfilter(*filters[i][j], u[:, j]) for j in range(2))
                                for i in range(2)])

    records = []
    for j in range(2):
        r = rng.standard_normal(n)
        u = np.zeros((n, 2))
        u[:, j] = r
        records.append(cross_spectra(r, u, plant_out(u), FS, Estimator.welch(PERIOD)))
    plant, rank, sigma = joint_input_output(records)
    f = records[0].f_hz
    assert np.all(rank[1:] == 2)
    for i in range(2):
        for j in range(2):
            _, h = scipy.signal.freqz(*filters[i][j], worN=f[1:160], fs=FS)
            assert np.max(np.abs(plant[1:160, i, j] / h - 1)) < 0.02, (i, j)
    assert np.all(records[0].coherence()[1:160] > 0.99)
    with pytest.raises(ValueError, match="no whole segment"):
        siso_response(np.zeros(100), np.zeros(100), FS, Estimator.welch(256))
