"""The prewhitened Welch estimate (StreamingWelch, three_channel) on a spectrum that its difference makes
blue: white below, a large high-pass component above (a platform's theta behind the loop has this shape).

The truth is the process' own PSD: for a sum of independent white noise and high-passed white noise,
S(f) = 2 a^2 / fs + 2 b^2 |H(e^{j 2 pi f / fs})|^2 / fs (one-sided; Bendat and Piersol, Random Data, 4th ed.,
eq. 5.68 for the one-sided PSD of a filtered process).  A least-squares line taken out of each segment of
the second difference carried the high band into the lowest bins, and the difference's gain then raised it
by 1e14: here the first bins read 1e10 times what they should (3e6 for the three-channel method).  Without
the line a drift below the first bin leaks in instead; the estimate takes the smaller of the two.
"""
import numpy as np
import scipy.signal

from offline_opt.analysis.streaming_welch import StreamingWelch, difference_gain
from offline_opt.analysis.three_channel import self_noise_psd
from offline_opt.analysis.welch_expected import expected_welch_psd

FS, NPERSEG = 1024.0, 8192


def _series(seed, n=1 << 19, white=1.0, high=30.0, corner_hz=20.0):
    rng = np.random.default_rng(seed)
    sos = scipy.signal.butter(4, corner_hz, btype="highpass", fs=FS, output="sos")
    truth = lambda f: 2 * white**2 / FS + 2 * high**2 * np.abs(scipy.signal.sosfreqz(sos, worN=f, fs=FS)[1]) ** 2 / FS
    return white * rng.standard_normal(n) + high * scipy.signal.sosfilt(sos, rng.standard_normal(n)), truth


def _expected(truth, f):
    """What the prewhitened estimate should give: the difference's PSD seen through the Hann window's kernel
    (welch_expected, as etiso analyze's prediction), its gain divided out.  At the lowest bins this is above
    the truth itself (3.6x at the first): the difference's f^4 spectrum leaks in from the next bins."""
    diffed = lambda v: truth(v) * difference_gain(v, FS, 2)
    return expected_welch_psd(diffed, FS, NPERSEG, f) / difference_gain(f, FS, 2)


def test_the_prewhitened_estimate_holds_the_lowest_bins():
    x, truth = _series(0)
    w = StreamingWelch(FS, NPERSEG, prewhiten=2)
    for chunk in np.array_split(x, 37):
        w.feed(chunk)
    f, p = w.result()
    low = slice(1, 17)  # 0.125-2 Hz: a decade and more below the high-pass band
    ratio = p[low] / _expected(truth, f[low])
    assert abs(np.mean(ratio) - 1.0) < 0.05 and np.all(np.abs(ratio - 1.0) < 0.35), ratio  # 127 averages a bin
    high = (f > 40) & (f < 400)
    assert abs(np.mean(p[high] / truth(f[high])) - 1.0) < 0.05
    # bin by bin the smaller of scipy's estimates on the second difference with a linear detrend and without
    both = [scipy.signal.welch(np.diff(x, 2), fs=FS, nperseg=NPERSEG, detrend=d)[1] for d in ("linear", False)]
    assert w.averages == (x.size - 2 - NPERSEG) // (NPERSEG // 2) + 1
    assert np.allclose(p[1:], np.minimum(*both)[1:] / difference_gain(f[1:], FS, 2), rtol=1e-9)


def test_the_three_channel_self_noise_holds_the_lowest_bins():
    """Three instruments reading one signal ten times their noise (white below, high-passed above), each with
    its own white noise: the method finds each one's noise, in the lowest bins too."""
    common, _ = _series(1, white=10.0)
    levels = (1.0, 1.5, 2.0)
    rng = np.random.default_rng(2)
    series = [common + level * rng.standard_normal(common.size) for level in levels]
    f, noise = self_noise_psd(series, FS, NPERSEG, prewhiten=2)
    low = slice(1, 17)
    for n, level in zip(noise, levels):
        white = lambda v, level=level: np.full_like(np.asarray(v, float), 2 * level**2 / FS)
        ratio = n[low] / _expected(white, f[low])
        assert abs(np.mean(ratio) - 1.0) < 0.15, (level, ratio)
