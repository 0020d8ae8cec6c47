"""Ground model, Peterson's curves and the percentile path on real data."""
import json
import subprocess

import numpy as np
import pytest

from offline_opt.models.configuration import load_configuration
from offline_opt.models.ground import ground_displacement_asd, ground_tilt_asd, peterson_displacement_asd, rayleigh_speed

# noise_anchors.md, "Peterson NLNM and NHNM, converted to displacement ASD" (checked).
ANCHORS = {0.1: (1.65e-8, 4.1e-6), 0.2: (5.5e-8, 8.3e-6), 1.0: (1.2e-10, 3.6e-8), 10.0: (1.0e-12, 6.7e-9)}


def test_peterson_conversion_matches_the_anchor_table():
    f = np.array(list(ANCHORS))
    nlnm, nhnm = peterson_displacement_asd(f)
    for i, fi in enumerate(f):
        assert nlnm[i] == pytest.approx(ANCHORS[fi][0], rel=0.03)
        assert nhnm[i] == pytest.approx(ANCHORS[fi][1], rel=0.03)


def test_model_lies_between_nlnm_and_nhnm():
    p = load_configuration("omnisens").ground
    f = np.logspace(-2, 1, 200)
    nlnm, nhnm = peterson_displacement_asd(f)
    x = ground_displacement_asd(p, f)
    assert np.all(x > nlnm) and np.all(x < nhnm)


def test_tilt_is_rayleigh_wave_slope():
    p = load_configuration("omnisens").ground
    f = np.array([0.05, 0.1, 1.0, 10.0, 50.0])
    expected = 2 * np.pi * f / np.array([3500.0, 3500.0, 2600.0, 1200.0, 1200.0]) * ground_displacement_asd(p, f)
    assert np.allclose(ground_tilt_asd(p, f), expected, rtol=1e-12)
    assert rayleigh_speed(p, [1.0])[0] == pytest.approx(2600.0)


def test_ground_asd_on_iu_anmo(etiso, obspy_data, tmp_path, env):
    out = tmp_path / "anmo.json"
    cmd = etiso + ["ground-asd", str(obspy_data / "IUANMO.seed"), "--response", str(obspy_data / "IUANMO.xml"),
                   "--percentile", "90", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    assert data["trace_id"] == "IU.ANMO.00.LHZ"
    f, asd = np.array(data["freq_hz"]), np.array(data["displacement_asd"])
    band = (f >= 0.01) & (f <= 0.4)
    nlnm, nhnm = peterson_displacement_asd(f[band])
    # A one-day 90th percentile of a GSN station lies between Peterson's models.
    assert np.all(asd[band] > nlnm) and np.all(asd[band] < nhnm)
    # The 90th percentile is above the 10th.
    from offline_opt.models.ground_records import percentile_ground_asd

    low = percentile_ground_asd(obspy_data / "IUANMO.seed", obspy_data / "IUANMO.xml", percentile=10)
    assert np.all(low.displacement_asd[band] <= asd[band])
    # Refuses to overwrite.
    again = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert again.returncode == 2 and "already exists" in again.stderr


@pytest.mark.parametrize("case", ["missing", "not_seed", "bad_percentile"])
def test_ground_asd_bad_input(etiso, obspy_data, tmp_path, env, case):
    seed, resp, pct = obspy_data / "IUANMO.seed", obspy_data / "IUANMO.xml", "90"
    if case == "missing":
        seed = tmp_path / "nope.seed"
    elif case == "not_seed":
        seed = tmp_path / "garbage.seed"
        seed.write_bytes(b"\x00not seed data" * 10)
    else:
        pct = "120"
    res = subprocess.run(etiso + ["ground-asd", str(seed), "--response", str(resp), "--percentile", pct],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert (str(seed) in res.stderr) or ("--percentile" in res.stderr)
