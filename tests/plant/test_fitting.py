"""Noise-colouring fits: Bode phase, recovery of known filters, and every configured fit."""
import numpy as np
import pytest

from offline_opt.plant.fitting import IN_BAND_MIN_DAMPING, fit_asd, minimum_phase
from offline_opt.plant.oustaloup import OustaloupWeight
from offline_opt.models.acausal import acausal_optimum


def _rational(f, zeros, poles, k=1.0):
    s = 2j * np.pi * np.asarray(f)[..., None]
    return k * np.prod(s - np.asarray(zeros), axis=-1) / np.prod(s - np.asarray(poles), axis=-1)


def test_bode_phase_of_a_known_minimum_phase_filter():
    zeros = [-2 * np.pi * 3.0]
    poles = [-2 * np.pi * 0.1, -2 * np.pi * (0.5 + 2j), -2 * np.pi * (0.5 - 2j)]
    f = np.logspace(-2, 2, 41)
    exact = np.unwrap(np.angle(_rational(f, zeros, poles)))
    exact -= 2 * np.pi * np.round((exact[0] - 0) / (2 * np.pi))
    phase = minimum_phase(f, lambda x: np.abs(_rational(x, zeros, poles)))
    assert np.max(np.abs(phase - exact)) < 0.01  # rad


def test_fit_recovers_a_known_filter():
    zeros = [-2 * np.pi * 2.0, -2 * np.pi * (0.3 + 0.9j), -2 * np.pi * (0.3 - 0.9j)]
    poles = [-2 * np.pi * 0.02, -2 * np.pi * 0.5, -2 * np.pi * (0.05 + 0.6j), -2 * np.pi * (0.05 - 0.6j), -2 * np.pi * 20]
    fit = fit_asd("known", lambda f: np.abs(_rational(f, zeros, poles, 3.0)), band_hz=(1e-2, 1e2), target_db=0.05)
    assert fit.worst_db < 0.05
    assert fit.order <= len(poles)
    f = np.logspace(-2, 2, 300)
    assert np.max(np.abs(20 * np.log10(np.abs(fit.response(f)) / np.abs(_rational(f, zeros, poles, 3.0))))) < 0.1


def test_configured_fits_are_within_1_db_stable_and_minimum_phase(plant):
    for name, fit in plant.fits.items():
        assert fit.worst_db <= 1.0, name
        assert np.all(fit.poles.real < 0), name
        assert np.all(fit.zeros.real <= 0), name
        assert len(fit.zeros) <= len(fit.poles), name
        # No root pair sharper than Q = 500 in the band, nor than Q = 12 a factor two outside it (there no data
        # constrain it: without the floor the T240 fit had a 70 dB peak at 3 mHz).
        lo, hi = (2 * np.pi * f for f in fit.band_hz)
        for roots in (fit.poles, fit.zeros):
            pairs = roots[np.abs(roots.imag) > 0]
            wn, zeta = np.abs(pairs), -pairs.real / np.abs(pairs)
            assert np.all(zeta >= IN_BAND_MIN_DAMPING * (1 - 1e-9)), name
            outside = (wn < lo / 2) | (wn > 2 * hi)
            assert np.all(zeta[outside] >= 0.04), (name, pairs[outside])
        # The state-space realisation has the same magnitude as the zpk form.
        f = np.logspace(-2, 2, 50)
        ss = np.abs(fit.ss().freqresp(f)[0, 0])
        assert np.allclose(ss, np.abs(fit.response(f)), rtol=1e-6), name


def test_oustaloup_within_0_1_db_and_slope():
    w = OustaloupWeight(alpha=0.5, band_hz=(1e-2, 1e2))
    f = np.logspace(-2, 2, 801)
    assert w.worst_db(f) < 0.1
    assert abs(w.response([1.0])[0]) == pytest.approx(1.0, rel=1e-12)
    slope = np.log10(abs(w.response([10.0])[0]) / abs(w.response([0.1])[0])) / 2
    assert slope == pytest.approx(-0.5, abs=0.005)
    assert w.ss().is_stable()


def test_acausal_optimum_bounds():
    rng = np.random.default_rng(7)
    a, b, c = rng.lognormal(size=(3, 100))
    xi = acausal_optimum(a, b, c)
    lowest = np.minimum(np.minimum(a, b), c)
    assert np.all(xi <= lowest)
    assert np.all(xi >= lowest / np.sqrt(3))
    # Two equal sources and one far above: xi = eta / sqrt(2).
    assert acausal_optimum(1.0, 1.0, 1e9) == pytest.approx(1 / np.sqrt(2))
