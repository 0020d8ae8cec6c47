"""`etiso optimize`: never overwrites, and a design it rejects leaves nothing behind that looks whole."""
import json
import subprocess

import pytest


def test_refuses_to_overwrite(etiso, env, tmp_path):
    (tmp_path / "filters.json").write_text("{}")
    res = subprocess.run(etiso + ["optimize", "omnisens", "--starts", "1", "--out", str(tmp_path)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 2 and "already exist" in res.stderr and "--force" in res.stderr
    assert (tmp_path / "filters.json").read_text() == "{}"


def test_bad_arguments(etiso, env, tmp_path):
    res = subprocess.run(etiso + ["optimize", "omnisens", "--starts", "0", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 2 and "--starts" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.slow
def test_one_start_is_exported_and_its_files_keep_their_promises(etiso, env, tmp_path):
    """BRS-T360, one start, seed 0: exported (exit 0, nothing else passes), and every file read back by a
    route of its own (tests/export/design_contract.py): the filters' three forms agree, the foton file holds
    them, and plant.npz closed by hand with them gives summary.json's H2 cost (1e-5) and H-infinity norm."""
    from tests.export.design_contract import check_filters_json, check_foton, check_plant_npz

    out = tmp_path / "design"
    res = subprocess.run(etiso + ["optimize", "brs_t360", "--starts", "1", "--jobs", "1", "--seed", "0", "--out",
                                  str(out), "--quiet"], capture_output=True, text=True, env=env, timeout=1200)
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["config"] == "brs_t360" and s["starts"] == 1 and s["seed"] == 0 and s["fs_hz"] == 1024.0
    assert s["stable"] and s["hinf_theta"] <= s["gamma_theta"] == 30.0
    assert len(s["costs_per_start"]) == 1 and s["costs_per_start"][0] == s["h2_cost"]
    # the full-order bounds (offline_opt.synthesis.riccati) order as they must around this design
    assert s["acausal_h2_cost"] < s["riccati_h2_cost_without_delay"] < s["riccati_h2_cost"]
    assert s["riccati_h2_cost"] <= s["riccati_x_loop_h2_cost"] * (1 + 1e-9) and s["riccati_x_loop_h2_cost"] < s["h2_cost"]
    doc = json.loads((out / "filters.json").read_text())
    assert doc["format"] == "et-isolation filters v1" and doc["config"] == "brs_t360" and doc["fs_hz"] == 1024.0
    assert {k: doc["filters"][k]["order"] for k in doc["filters"]} == {
        "H_theta": s["orders"]["H_theta"], "K_theta": s["orders"]["K_theta"], "H_x": s["orders"]["H_x"],
        "K_x": s["orders"]["K_x"]}
    check_filters_json(doc)
    check_foton((out / "filters_foton.txt").read_text(), doc)
    check_plant_npz(out)
    _prediction_is_the_platform(out, s)
    assert (out / "bode.png").stat().st_size > 0
    eng = doc["engagement"]
    assert eng["max_ramp_s"] is None or eng["max_ramp_s"] > 0
    assert len(eng["growth_rate_per_s"]) == len(eng["gains"])


def _prediction_is_the_platform(out, s):
    """The design plant (coupled) and the node graph's sampled model hold the same physics: the design's
    promised band RMS (summary.json) and the graph's prediction from the exported sections agree within
    1 dB below 1 Hz; closed loop / xi is never below 1 on a log average."""
    import numpy as np

    from offline_opt.models.configuration import load_configuration
    from offline_opt.models.spectra import PLATFORM_BANDS, band_rms_of
    from offline_opt.plant.sampled_graph import SampledGraph
    from offline_opt.runtime.filter_file import read_filter_file

    assert set(s["predicted_band_rms"]) == {"x", "theta"} and s["predicted_band_rms_units"] == {"x": "m", "theta": "rad"}
    design = read_filter_file(out / "filters.json", 1024.0)
    graph = SampledGraph(load_configuration("brs_t360"), design.sos, 1024.0, design.structure)
    for i, loop in enumerate(("x", "theta")):
        assert set(s["predicted_band_rms"][loop]) == set(PLATFORM_BANDS)
        rms = band_rms_of(lambda f, i=i: np.sqrt(graph.platform_psd(f)[i]), PLATFORM_BANDS)
        for band in ("0.01-0.1", "0.1-0.5"):
            db = 20 * np.log10(rms[band] / s["predicted_band_rms"][loop][band])
            assert abs(db) < 1.0, (loop, band, db)
        assert 0.99 < s["xi_log_ratio"][loop] < 1e3


@pytest.mark.slow
def test_a_bound_no_start_can_meet_is_rejected_and_nothing_is_written(etiso, env, tmp_path):
    """gamma_theta = 0.01, three orders of magnitude below the norms that designs reach (8.5 and 14 in the
    shipped runs): exit 3, a reason, and an empty folder."""
    out = tmp_path / "design"
    res = subprocess.run(etiso + ["optimize", "brs_t360", "--starts", "1", "--jobs", "1", "--seed", "0", "--gamma",
                                  "0.01", "--out", str(out), "--quiet"], capture_output=True, text=True, env=env,
                         timeout=1200)
    assert res.returncode == 3, res.stderr
    assert "design rejected" in res.stderr and "gamma_theta = 0.01" in res.stderr
    assert not out.exists() or not any(out.iterdir())  # nothing written, not even a partial file
