"""Exported filters: SOS against the continuous design, foton layout, and the discrete-time check."""
import json

import numpy as np
import pytest
import scipy.signal

from offline_opt.synthesis.discrete import discrete_closed_loop_poles, sampled_loop_poles
from offline_opt.export.design_files import filter_record
from offline_opt.export.foton import foton_text
from offline_opt.statespace import StateSpace, zpk_to_ss


def test_sos_follow_the_continuous_filter_below_nyquist():
    fs = 1024.0
    sys = zpk_to_ss([-2 * np.pi * 0.3, -2 * np.pi * 0.3], [-2 * np.pi * 0.01, -2 * np.pi * (5 + 5j), -2 * np.pi * (5 - 5j)], 100.0)
    rec = filter_record("K_x", sys, fs)
    f = np.logspace(-2, 1, 30)
    _, h = scipy.signal.sosfreqz(np.array(rec["sos"]), worN=f, fs=fs)
    cont = sys.freqresp(f)[0, 0]
    # Tustin warps frequency by tan(pi f / fs) / (pi f / fs): < 0.04% below 10 Hz.
    assert np.allclose(h, cont, rtol=2e-3)
    assert json.loads(json.dumps(rec))["order"] == 3


def test_foton_layout():
    sys = zpk_to_ss([-1.0], [-2.0, -30.0], 5.0)
    doc = {"fs_hz": 1024.0, "filters": {"K_x": filter_record("K_x", sys, 1024.0)}}
    text = foton_text(doc)
    lines = text.splitlines()
    assert lines[0] == "# MODULES ETISO_K_X"
    assert lines[1] == "# SAMPLING RATE 1024"
    design = [ln for ln in lines if ln.startswith("# DESIGN ETISO_K_X 0 zpk(")]
    assert design and design[0].endswith('"n")')
    data = [ln for ln in lines if ln.startswith("ETISO_K_X 0 21 ")]
    fields = data[0].split()
    n_sos = int(fields[3])
    gain = float(fields[7])
    coefs = [float(x) for x in fields[8:]] + [float(x) for ln in lines[lines.index(data[0]) + 1:] for x in ln.split()]
    assert len(coefs) == 4 * n_sos
    # Rebuild H(z) = gain prod (1 + b1 z^-1 + b2 z^-2)/(1 + a1 z^-1 + a2 z^-2) and compare with the SOS.
    z = np.exp(2j * np.pi * np.array([0.1, 3.0]) / 1024.0)
    H = gain * np.ones_like(z)
    for a1, a2, b1, b2 in np.array(coefs).reshape(-1, 4):
        H *= (1 + b1 / z + b2 / z**2) / (1 + a1 / z + a2 / z**2)
    _, ref = scipy.signal.sosfreqz(np.array(doc["filters"]["K_x"]["sos"]), worN=np.array([0.1, 3.0]), fs=1024.0)
    assert np.allclose(H, ref, rtol=1e-10)


@pytest.mark.parametrize("config", ["omnisens", "brs_t360"])
def test_a_whole_filter_file_and_its_foton_file_describe_the_same_filters(config, nominal_filters):
    """Every filter of a real design (the nominal one): its ss, zpk and sections agree (the sections exactly at
    the bilinear transform's warped frequency), and the foton file, parsed back, holds the same sections
    and the same zpk (tests/export/design_contract.py; numpy and scipy only)."""
    from tests.export.design_contract import check_filters_json, check_foton

    doc = json.loads(nominal_filters[config].read_text())
    check_filters_json(doc)
    check_foton(foton_text(doc), doc)
    # the checks see a wrong coefficient: one section's b1 off by 1e-6 in the foton file
    broken = foton_text(doc).splitlines()
    i = next(i for i, ln in enumerate(broken) if ln.startswith("ETISO_K_X 0 21 "))
    fields = broken[i].split()
    fields[10] = f"{float(fields[10]) * (1 + 1e-6):.16e}"
    broken[i] = " ".join(fields)
    with pytest.raises(AssertionError, match="foton sections"):
        check_foton("\n".join(broken) + "\n", doc)


def test_discrete_loop_with_delay_matches_the_analytic_poles():
    """x' = -a x + u, y = x, u = -k y sampled with ZOH, a one-sample delay: poles from the characteristic equation."""
    a, k, fs = 1.0, 30.0, 100.0
    # Generalized plant with one w, one z, one y, one u: z = x, y = x; positive interconnection u = K y with K = -k.
    P = StateSpace([[-a]], [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 0.0], [0.0, 0.0]])
    K = StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[-k]])
    poles = np.sort_complex(discrete_closed_loop_poles(P, [K], fs, n_u=1, delayed=(0,)))
    T = 1 / fs
    ad, bd = np.exp(-a * T), (1 - np.exp(-a * T)) / a
    # x+ = ad x + bd d ; d+ = -k x  ->  z^2 - ad z + k bd = 0
    expected = np.sort_complex(np.roots([1.0, -ad, k * bd]).astype(complex))
    assert np.allclose(poles, expected, atol=1e-12)
    # The loop-by-loop form: plant p = 1/(s + a), filter K = k, command -K y one sample late.
    p = StateSpace([[-a]], [[1.0]], [[1.0]], [[0.0]])
    loop = np.sort_complex(sampled_loop_poles(p, StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[k]]), fs))
    assert np.allclose(loop, expected, atol=1e-12)


def test_the_phase_margin_is_the_crossing_nearest_the_critical_point():
    from offline_opt.synthesis.discrete import loop_margins

    f = np.logspace(0, 3, 30001)
    bump = 2.0 * np.exp(-(((np.log(f) - np.log(100.0)) / 0.05) ** 2))  # |L| back above 1 near 100 Hz
    phase = np.where(f < 50.0, -150.0, 69.0)  # -150 deg at the 12 Hz crossing, +69 at the two near 100 Hz
    m = loop_margins((12.0 / f + bump) * np.exp(1j * np.radians(phase)), f)
    assert len(m["ugf_hz"]) == 3 and m["ugf_hz"][0] == pytest.approx(12.0, rel=1e-3)
    assert m["phase_margin_deg"] == pytest.approx(30.0, abs=1e-6)  # not -111: +69 deg is 111 deg from -180
    single = loop_margins(12.0 / f * np.exp(1j * np.radians(-210.0)), f)
    assert single["phase_margin_deg"] == pytest.approx(-30.0, abs=1e-6)  # a crossing beyond -180 stays negative
