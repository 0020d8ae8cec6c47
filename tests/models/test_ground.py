"""Ground: the ET candidate sites against their public files, a user's percentile ASD, the parametric stress
case, Peterson's curves, and the percentile path on real data."""
import dataclasses
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from offline_opt.config import Sources
from offline_opt.errors import ConfigError
from offline_opt.models.configuration import load_configuration
from offline_opt.models.ground import (GroundParams, ParametricGround, ground_model, load_site,
                                       peterson_displacement_asd)
from offline_opt.models.noise_models import NoiseModels

# Peterson NLNM and NHNM (obspy.signal.spectral_estimation.get_nlnm/get_nhnm), converted to displacement ASD.
ANCHORS = {0.1: (1.65e-8, 4.1e-6), 0.2: (5.5e-8, 8.3e-6), 1.0: (1.2e-10, 3.6e-8), 10.0: (1.0e-12, 6.7e-9)}

# The public files read (lpesenti/Archimedes_repo, ET-NoiseBudget-master/acoustic_spectra/rwave_spectrum_*.txt):
# PSDs in m^2/Hz at 0.1, 0.2, 0.5, 1 and 10 Hz, typed in here from the files themselves, not from our YAML.
SITE_PSD = {"sos_enattos": {0.1: 1.28021e-14, 0.2: 2.00984e-14, 0.5: 1.29241e-16, 1.0: 1.61169e-18, 10.0: 6.41624e-22},
            "terziet": {0.1: 6.41624e-15, 0.2: 4.01015e-15, 0.5: 1.5399e-16, 1.0: 1.92487e-18, 10.0: 3.20812e-18}}
# ... and rwave_dispersion_*.txt: Rayleigh phase speed (m/s).
SITE_SPEED = {"sos_enattos": {0.1: 3500.0, 0.3: 3000.0, 1.0: 2600.0, 10.0: 1200.0},
              "terziet": {0.1: 3500.0, 1.0: 1500.0, 10.0: 250.0}}


def test_peterson_conversion_matches_the_anchor_table():
    f = np.array(list(ANCHORS))
    nlnm, nhnm = peterson_displacement_asd(f)
    for i, fi in enumerate(f):
        assert nlnm[i] == pytest.approx(ANCHORS[fi][0], rel=0.03)
        assert nhnm[i] == pytest.approx(ANCHORS[fi][1], rel=0.03)


def test_the_peterson_tables_are_obspys():
    """The tables read from obspy's file (without importing obspy.signal) are what its functions return."""
    from obspy.signal.spectral_estimation import get_nhnm, get_nlnm

    from offline_opt.models.ground import peterson_tables

    periods, low, high = peterson_tables()
    for (p, db), ours in ((get_nlnm(), low), (get_nhnm(), high)):
        assert np.array_equal(p, periods) and np.array_equal(db, ours)


@pytest.mark.parametrize("site", ["sos_enattos", "terziet"])
def test_a_site_is_its_public_file_with_the_asd_the_square_root_of_its_psd(site):
    """Unsmoothed, the site model is the file at its points: the ASD is sqrt(PSD) (the files hold m^2/Hz)."""
    g = load_site(site)
    f = np.array(list(SITE_PSD[site]))
    assert np.allclose(g.displacement_asd(f), np.sqrt(list(SITE_PSD[site].values())), rtol=1e-9, atol=0)
    fs = np.array(list(SITE_SPEED[site]))
    assert np.allclose(g.rayleigh_speed(fs), list(SITE_SPEED[site].values()), rtol=1e-9, atol=0)
    assert np.allclose(g.tilt_asd(fs), 2 * np.pi * fs / np.array(list(SITE_SPEED[site].values())) * g.displacement_asd(fs),
                       rtol=1e-12, atol=0)


@pytest.mark.parametrize("name", ["omnisens", "brs_t360"])
def test_the_configurations_ground_follows_the_sos_enattos_file(name):
    """The shipped configurations design on Sos Enattos, smoothed over 0.03 decade: within 1 dB of the file at
    0.1, 0.2, 0.5 and 1 Hz, and within 2.5 dB at 10 Hz, a line one table step wide (the smoothing's cost,
    stated in the configs)."""
    cfg = load_configuration(name)
    assert cfg.ground.site == "sos_enattos" and cfg.ground.smoothing_decades == 0.03
    x = NoiseModels(cfg).ground("x", list(SITE_PSD["sos_enattos"]))
    db = 20 * np.log10(x / np.sqrt(list(SITE_PSD["sos_enattos"].values())))
    assert np.all(np.abs(db[:4]) < 1.0) and abs(db[4]) < 2.5, db


def test_outside_the_file_the_site_keeps_its_nlnm_ratio_below_and_a_flat_acceleration_above():
    g = load_site("sos_enattos")
    nlnm = peterson_displacement_asd([0.1, 0.02])[0]
    assert g.displacement_asd([0.02])[0] / nlnm[1] == pytest.approx(np.sqrt(1.28021e-14) / nlnm[0], rel=1e-6)
    top = np.sqrt(1.0266e-21)  # the file's last point, 50 Hz
    assert g.displacement_asd([100.0])[0] == pytest.approx(top * (50.0 / 100.0) ** 2, rel=1e-9)


def test_the_parametric_stress_case_lies_between_nlnm_and_nhnm():
    p = ParametricGround(lf_asd=1.0e-6, lf_f_hz=1.0e-2, lf_slope=2.0, ms_asd=3.0e-7, ms_f_hz=0.18, ms_sigma=0.6,
                         hf_asd=5.0e-9, hf_f_hz=1.0, hf_slope=2.0)
    g = ground_model(GroundParams(parametric=p, rayleigh_f_hz=(0.1, 1.0), rayleigh_speed_m_s=(3500.0, 2600.0)))
    f = np.logspace(-2, 1, 200)
    nlnm, nhnm = peterson_displacement_asd(f)
    x = g.displacement_asd(f)
    assert np.all(x > nlnm) and np.all(x < nhnm)


def _anmo_percentile(etiso, obspy_data, tmp_path, env) -> Path:
    out = tmp_path / "anmo.json"
    cmd = etiso + ["ground-asd", str(obspy_data / "IUANMO.seed"), "--response", str(obspy_data / "IUANMO.xml"),
                   "--percentile", "90", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "note: IU.ANMO.00.LHZ is a vertical channel" in res.stderr  # the only channel of obspy's test day
    return out, cmd


def _plain_percentile_asd(obspy_data, freq_hz, percentile):
    """The displacement ASD percentile of IU.ANMO by the plain route (the reference of the test below)."""
    import obspy
    import scipy.signal

    tr = obspy.read(str(obspy_data / "IUANMO.seed")).merge()[0]
    tr.detrend("linear")
    tr.remove_response(inventory=obspy.read_inventory(str(obspy_data / "IUANMO.xml")), output="ACC",
                       pre_filt=(0.002, 0.004, 0.4, 0.45), water_level=None)
    fs, x = tr.stats.sampling_rate, np.asarray(tr.data, float)
    hour = int(3600 * fs)
    psds = np.array([scipy.signal.welch(x[i:i + hour], fs=fs, nperseg=512, noverlap=384, detrend="linear")[1]
                     for i in range(0, x.size - hour + 1, hour // 2)])
    f = np.fft.rfftfreq(512, 1 / fs)
    smoothed = np.array([psds[:, (f >= fc / np.sqrt(2)) & (f <= fc * np.sqrt(2))].mean(axis=1) for fc in freq_hz]).T
    return np.sqrt(np.percentile(smoothed, percentile, axis=0)) / (2 * np.pi * np.asarray(freq_hz)) ** 2


def test_ground_asd_on_iu_anmo(etiso, obspy_data, tmp_path, env):
    out, cmd = _anmo_percentile(etiso, obspy_data, tmp_path, env)
    data = json.loads(out.read_text())
    assert data["trace_id"] == "IU.ANMO.00.LHZ" and data["component"] == "vertical" and "horizontal" in data["note"]
    f, asd = np.array(data["freq_hz"]), np.array(data["displacement_asd"])
    band = (f >= 0.01) & (f <= 0.3)
    assert band.sum() > 30
    nlnm, nhnm = peterson_displacement_asd(f[band])
    # A one-day 90th percentile of a GSN station lies between Peterson's models ...
    assert np.all(asd[band] > nlnm) and np.all(asd[band] < nhnm)
    # ... and is, within 1 dB, what a plain route gives: obspy's remove_response in the time domain, scipy's
    # Welch of each half-overlapping hour, one-octave power means, the 90th percentile over the hours.
    db = 20 * np.log10(asd[band] / _plain_percentile_asd(obspy_data, f[band], 90))
    assert np.all(np.abs(db) < 1.0), db
    # The 90th percentile is above the 10th.
    from offline_opt.models.ground_records import percentile_ground_asd

    low = percentile_ground_asd(obspy_data / "IUANMO.seed", obspy_data / "IUANMO.xml", percentile=10)
    assert np.all(low.displacement_asd[band] <= asd[band])
    # Refuses to overwrite.
    again = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert again.returncode == 2 and "already exists" in again.stderr


def test_ground_asd_gives_the_level_of_a_synthetic_record_of_known_psd(tmp_path):
    """An analytic reference for the whole route (MiniSEED, StationXML response, the window PSDs, the
    conversion to displacement): 12 h of white acceleration of one-sided PSD A^2 (variance A^2 fs/2),
    written in counts through a flat response of 1e9 counts per m/s^2.  The displacement ASD must be
    A/(2 pi f)^2.  The median of 23 windows, each an octave of bins and 13 segments averaged, is within a
    few hundredths of a dB of the mean; 0.5 dB holds it.  A one-sided/two-sided mix-up (3 dB) fails.
    """
    import obspy
    from obspy.core.inventory import Channel, Inventory, Network, Site, Station
    from obspy.core.inventory.response import Response

    from offline_opt.models.ground_records import percentile_ground_asd

    fs, level, counts_per_si = 1.0, 1.0e-7, 1.0e9
    acc = np.random.default_rng(0).standard_normal(int(12 * 3600 * fs)) * level * np.sqrt(fs / 2)
    start = obspy.UTCDateTime(2020, 1, 1)
    tr = obspy.Trace(acc * counts_per_si, header={"network": "XX", "station": "SYN", "location": "00",
                                                  "channel": "LHE", "sampling_rate": fs, "starttime": start})
    tr.write(str(tmp_path / "syn.mseed"), format="MSEED", encoding="FLOAT64")
    resp = Response.from_paz(zeros=[], poles=[], stage_gain=counts_per_si, stage_gain_frequency=0.1,
                             input_units="M/S**2", output_units="COUNTS", normalization_frequency=0.1)
    cha = Channel(code="LHE", location_code="00", latitude=0.0, longitude=0.0, elevation=0.0, depth=0.0,
                  sample_rate=fs, response=resp, azimuth=90.0, dip=0.0, start_date=start - 86400)
    sta = Station(code="SYN", latitude=0.0, longitude=0.0, elevation=0.0, channels=[cha], site=Site(name="syn"))
    Inventory(networks=[Network(code="XX", stations=[sta])], source="test").write(str(tmp_path / "syn.xml"),
                                                                                   format="STATIONXML")
    g = percentile_ground_asd(tmp_path / "syn.mseed", tmp_path / "syn.xml", percentile=50)
    f = g.freq_hz
    band = (f > 0.01) & (f < 0.3)
    assert band.sum() > 30
    db = 20 * np.log10(g.displacement_asd[band] / (level / (2 * np.pi * f[band]) ** 2))
    assert np.all(np.abs(db) < 0.5), db


ANMO_GROUND = """ground:
  asd_file: anmo.json
  smoothing_decades: 0.0
  rayleigh_f_hz: [0.1, 1.0]
  rayleigh_speed_m_s: [3500.0, 2600.0]
  sources:
    asd_file: "checked: IU.ANMO (obspy's test data), a day's 90th percentile by etiso ground-asd"
    smoothing_decades: "assumed: none"
    rayleigh_f_hz: "assumed: a test's phase speeds"
    rayleigh_speed_m_s: "assumed: a test's phase speeds"
"""


def _with_ground(path, ground_block: str) -> str:
    """The shipped omnisens configuration with its ground section replaced."""
    lines = open(path).read().splitlines(keepends=True)
    start = next(i for i, line in enumerate(lines) if line.startswith("ground:"))
    end = next(i for i in range(start + 1, len(lines)) if lines[i][:1] not in (" ", "\n"))
    return "".join(lines[:start]) + ground_block + "".join(lines[end:])


def test_a_configuration_designs_on_a_users_percentile_asd(etiso, obspy_data, tmp_path, env):
    """ground: {asd_file: ...}: the JSON of etiso ground-asd on IU.ANMO is the design's ground (read relative to
    the configuration file's folder), with the Rayleigh speeds given beside it; a missing file is named."""
    out, _ = _anmo_percentile(etiso, obspy_data, tmp_path, env)
    cfg_path = tmp_path / "anmo_cfg.yaml"
    cfg_path.write_text(_with_ground(load_configuration("omnisens").path, ANMO_GROUND))
    models = NoiseModels(load_configuration(str(cfg_path)))
    data = json.loads(out.read_text())
    f, asd = np.array(data["freq_hz"]), np.array(data["displacement_asd"])
    inside = (f >= 0.01) & (f <= 0.3) & np.isfinite(asd)
    assert inside.sum() > 20
    assert np.allclose(models.ground("x", f[inside]), asd[inside], rtol=1e-9, atol=0)
    slow = inside & (f <= 0.1)  # where the phase speed is the table's first, 3500 m/s
    assert slow.sum() > 10
    assert np.allclose(models.ground("theta", f[slow]), 2 * np.pi * f[slow] / 3500.0 * asd[slow], rtol=1e-9, atol=0)
    out.unlink()
    with pytest.raises(ConfigError, match="anmo.json"):
        load_configuration(str(cfg_path))


def test_the_ground_section_takes_exactly_one_source():
    with pytest.raises(ConfigError, match="exactly one of site, asd_file, parametric"):
        GroundParams(site="terziet", asd_file="x.json").validate("cfg.yaml", "ground")
    with pytest.raises(ConfigError, match="rayleigh_f_hz"):
        GroundParams(asd_file="x.json").validate("cfg.yaml", "ground")
    assert dataclasses.replace(GroundParams(site="terziet"), sources=Sources()).site == "terziet"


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


def test_xi_band_rms_is_the_integral_of_xi_squared_over_each_band():
    """etiso models' xi_band_rms against scipy's adaptive quadrature of xi^2 over each band."""
    import scipy.integrate

    from offline_opt.models.spectra import XI_BANDS, band_rms_of

    models = NoiseModels(load_configuration("brs_t360"))
    for loop in ("x", "theta"):
        got = band_rms_of(lambda f: models.xi(loop, f, weighted=False), XI_BANDS)
        for name, (lo, hi) in XI_BANDS.items():
            # in ln f, where xi^2 f is smooth enough for quad
            value, _err = scipy.integrate.quad(lambda u: models.xi(loop, [np.exp(u)], weighted=False)[0] ** 2 * np.exp(u),
                                               np.log(lo), np.log(hi), limit=400, epsrel=1e-8)
            assert got[name] == pytest.approx(np.sqrt(value), rel=1e-3), (loop, name)
