"""The three-channel method (Sleeman et al. 2006) against three synthetic series of known noise."""
import numpy as np
import pytest
import scipy.signal

from offline_opt.analysis.three_channel import self_noise_psd

FS = 64.0


def test_each_instruments_noise_is_found_under_a_common_signal_above_it_through_other_responses():
    rng = np.random.default_rng(21)
    n = 2**19
    common = scipy.signal.lfilter(*scipy.signal.butter(1, 0.5, fs=FS), rng.standard_normal(n)) * 0.2
    # each instrument its own response to the motion (a gain and a pole), and a known white self-noise
    responses = [scipy.signal.butter(1, fc, fs=FS) for fc in (20.0, 25.0, 15.0)]
    gains, levels = (1.0, 0.9, 1.2), (0.05, 0.1, 0.2)
    series = [g * scipy.signal.lfilter(b, a, common) + lvl * rng.standard_normal(n)
              for (b, a), g, lvl in zip(responses, gains, levels)]
    f, noise = self_noise_psd(series, FS, nperseg=4096)
    band = (f > 0.1) & (f < 10.0)
    edges = 10 ** np.arange(-1.0, 1.0 + 1e-9, 1 / 6)
    for estimate, lvl in zip(noise, levels):
        truth = 2 * lvl**2 / FS
        errors_db = np.array([10 * np.log10(np.nanmean(estimate[(f >= lo) & (f < hi) & band]) / truth)
                              for lo, hi in zip(edges[:-1], edges[1:])])
        # the estimate is a ratio of cross spectra, heavy-tailed where a band has few bins: one band in
        # twelve may stray past 1 dB (seen once in three seeds, at 0.15 Hz: -2.7 dB), none past 3 dB
        assert np.count_nonzero(np.abs(errors_db) < 1.0) >= 11, (lvl, errors_db)
        assert np.all(np.abs(errors_db) < 3.0) and abs(np.median(errors_db)) < 0.3, (lvl, errors_db)
    # the plain PSD of one instrument is the common signal's, far above its noise
    psd = scipy.signal.welch(series[0], fs=FS, nperseg=4096)[1]
    assert np.median(psd[(f > 0.1) & (f < 0.5)]) > 10 * 2 * levels[0] ** 2 / FS


def test_other_than_three_series_are_refused():
    with pytest.raises(ValueError, match="three series"):
        self_noise_psd([np.zeros(1024)] * 2, FS, nperseg=256)
