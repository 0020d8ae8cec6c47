"""Band RMS from a spectrum: on a log grid (models) and on Welch bins (bags)."""
import numpy as np
import pytest

from offline_opt.models.spectra import band_rms, band_rms_binned


def test_binned_band_rms_of_a_white_psd_is_s_times_the_bandwidth():
    f = np.arange(1, 2049) / 32.0  # 32 s Welch segments
    assert band_rms_binned(f, np.full(f.size, 3.0), 0.1, 0.5) ** 2 == pytest.approx(9.0 * 0.4, rel=1e-12)


def test_binned_band_rms_keeps_the_band_edges_of_a_red_spectrum():
    # PSD = f^-6 (the platform's x in the microseism): the integral over 0.1-0.5 Hz is (0.1^-5 - 0.5^-5) / 5.
    # Bin centres at k/32 Hz; the trapezoid between them starts at 0.125 Hz and loses 60 % of the power.
    f = np.arange(1, 2049) / 32.0
    exact = np.sqrt((0.1 ** -5 - 0.5 ** -5) / 5)
    asd = f ** -3.0
    assert band_rms_binned(f, asd, 0.1, 0.5) == pytest.approx(exact, rel=0.15)
    assert band_rms(f, asd, 0.1, 0.5) < 0.7 * exact  # why the bins' own widths are used


def test_binned_band_rms_refuses_a_log_grid():
    with pytest.raises(ValueError, match="uniform"):
        band_rms_binned(np.logspace(-1, 1, 50), np.ones(50), 0.2, 2.0)
