"""End to end: a real lockstep run of the graph, its bag analysed; measured against predicted; bad bags refused."""
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def run60(tmp_path_factory, nominal_filters, etiso):
    """60 s of OmniSens in lockstep with the nominal filters, and its analysis."""
    d = tmp_path_factory.mktemp("analysis")
    # no ROS_DOMAIN_ID: each `etiso sim` reserves a domain no other run on the machine holds
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    env.update(PYTHONPATH=str(ROOT), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    bag = d / "bag"
    res = subprocess.run(etiso + ["sim", "omnisens", "--filters", str(nominal_filters["omnisens"]), "--duration", "60",
                                  "--bag", str(bag)], env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    res = subprocess.run(etiso + ["analyze", str(bag), "--out", str(d / "an")], env=env, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    return bag, d / "an", env


def test_analysis_files_and_keys(run60):
    _bag, out, _env = run60
    r = json.loads((out / "asd.json").read_text())
    for loop in ("x", "theta"):
        for k in ("measured", "predicted", "open", "xi"):
            assert len(r[f"{loop}_{k}"]) == len(r["freq_hz"])
        a = r["agreement"][loop]
        assert {"median_db", "worst_db", "band_hz"} <= set(a)
    assert (out / "report.md").exists() and (out / "budget_x.png").stat().st_size > 10_000
    w = r["welch"]
    # 2 s segments, half overlapping, over what the automatic start-up discard leaves of the 60 s
    assert w["nperseg"] == 2048 and 8.0 <= w["discarded_s"] < 30.0
    assert abs(w["averages"] - ((60.0 - w["discarded_s"]) * 1024 - 2048) // 1024 - 1) <= 1
    b = r["band_rms"]  # 2 s segments: 0.5 Hz bins, the first covering 0.25-0.75 Hz
    assert b["not_covered"] == ["0.01-0.1"] and set(b["x"]) == set(b["theta"]) == {"0.1-0.5", "0.5-5", "5-100"}
    assert b["x"]["0.1-0.5"]["from_hz"] == 0.25 and b["x"]["0.5-5"]["from_hz"] == 0.5
    for loop in ("x", "theta"):
        for v in b[loop].values():
            assert v["measured_over_xi"] == pytest.approx(v["measured"] / v["xi"])
            assert v["measured_over_open"] == pytest.approx(v["measured"] / v["open"])
            assert 0.5 < v["measured"] / v["predicted"] < 2.0  # the agreement test holds it to dB; here, sanity


def test_the_noise_budget_is_each_sources_share_of_the_prediction(run60):
    """asd.json's sources: one curve per independent source of offline_opt.models.sources, in the units of
    x_predicted / theta_predicted, adding in power to them; the budget figures drawn from them."""
    from offline_opt.models.sources import SOURCES

    _bag, out, _env = run60
    r = json.loads((out / "asd.json").read_text())
    for loop in ("x", "theta"):
        shares = r["sources"][loop]
        assert list(shares) == [src.name for src in SOURCES]
        total = np.sqrt(np.sum([np.square(v) for v in shares.values()], axis=0))
        assert np.allclose(total, r[f"{loop}_predicted"], rtol=1e-9, atol=0)
        # the ground's share of x dominates where the loop has no gain (open loop there, above the UGF
        # nothing but ground and sensor noise): at the top of the band, within a factor 2 of the open loop
        assert 0.5 < shares["x_g" if loop == "x" else "theta_g"][-1] / r[f"{loop}_open"][-1] < 2.0
    assert set(r["source_labels"]) == {src.name for src in SOURCES}
    assert (out / "budget_theta.png").stat().st_size > 10_000


def test_the_budget_in_another_basis(run60, tmp_path, etiso):
    bag, _out, env = run60
    res = subprocess.run(etiso + ["analyze", str(bag), "--out", str(tmp_path / "acc"), "--basis", "acceleration"],
                         env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (tmp_path / "acc" / "budget_x.png").stat().st_size > 10_000
    bad = subprocess.run(etiso + ["analyze", str(bag), "--out", str(tmp_path / "bad"), "--basis", "jerk"],
                         env=env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--basis" in bad.stderr and not (tmp_path / "bad").exists()


def test_measured_agrees_with_predicted(run60):
    """Issue 5: signed median within +-0.5 dB and every band within +-2 dB, for both loops."""
    _bag, out, _env = run60
    r = json.loads((out / "asd.json").read_text())
    for loop in ("x", "theta"):
        a = r["agreement"][loop]
        assert len(a["bands"]) >= 8
        assert abs(a["median_db"]) <= 0.5, (loop, a["median_db"])
        assert abs(a["worst_db"]) <= 2.0, (loop, [round(b["db"], 2) for b in a["bands"]])


@pytest.mark.parametrize("case", ["no_platform", "truncated", "too_short", "no_metadata"])
def test_bad_bags_are_refused(run60, tmp_path, case, etiso, nominal_filters):
    bag, _out, env = run60
    target = tmp_path / "bag"
    if case == "no_platform":
        # a real bag, but only with the command topic
        from rosbags.rosbag2 import Reader, StoragePlugin, Writer

        from offline_opt.analysis.bag_io import typestore_with_schema

        store = typestore_with_schema()
        with Reader(bag) as rd, Writer(target, version=9, storage_plugin=StoragePlugin.MCAP) as wr:
            conns = [c for c in rd.connections if c.topic == "/controller/command"]
            out_conn = wr.add_connection("/controller/command", conns[0].msgtype, typestore=store)
            for _c, t, raw in rd.messages(connections=conns):
                wr.write(out_conn, t, raw)
        expect = "/platform/motion"
    elif case == "truncated":
        shutil.copytree(bag, target)
        (mcap,) = target.glob("*.mcap")
        data = mcap.read_bytes()
        mcap.write_bytes(data[: len(data) // 2])
        expect = "truncated"
    elif case == "too_short":
        from rosbags.rosbag2 import Reader, StoragePlugin, Writer

        from offline_opt.analysis.bag_io import typestore_with_schema

        store = typestore_with_schema()
        with Reader(bag) as rd, Writer(target, version=9, storage_plugin=StoragePlugin.MCAP) as wr:
            conns = [c for c in rd.connections if c.topic == "/platform/motion"]
            out_conn = wr.add_connection("/platform/motion", conns[0].msgtype, typestore=store)
            for i, (_c, t, raw) in enumerate(rd.messages(connections=conns)):
                if i >= 300:
                    break
                wr.write(out_conn, t, raw)
        expect = "too short"
    else:
        shutil.copytree(bag, target)
        (target / "metadata.yaml").unlink()
        expect = "metadata.yaml"
    out = tmp_path / "an"
    res = subprocess.run(etiso + ["analyze", str(target), "--out", str(out), "--config", "omnisens",
                                  "--filters", str(nominal_filters["omnisens"])], env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    assert expect in res.stderr and "Traceback" not in res.stderr
    assert not (out / "asd.json").exists()


def test_the_streamed_mcap_reads_what_rosbags_reads(tmp_path):
    """bag_io.stream_messages (our record-by-record MCAP reader, one chunk in memory) against rosbags'
    Reader: the same raw messages per topic, in the same order; a cut chunk is an error, not an end."""
    import importlib.util

    from offline_opt.analysis.bag_io import open_reader, stream_messages

    spec = importlib.util.spec_from_file_location("bench_analysis", ROOT / "benchmarks" / "analysis.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    bag = tmp_path / "bag"
    bench.write_bag(bag, 12.0, 256.0, tmp_path / "filters.json")
    topics = set(bench.TOPICS)
    ours: dict = {}
    for topic, _t, raw in stream_messages(bag, topics):
        ours.setdefault(topic, []).append(bytes(raw))
    reader = open_reader(bag)
    theirs: dict = {}
    try:
        for conn, _t, raw in reader.messages():
            if conn.topic in topics:
                theirs.setdefault(conn.topic, []).append(bytes(raw))
    finally:
        reader.close()
    assert ours.keys() == topics and ours == theirs
    (mcap,) = bag.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="cut|past the end"):
        sum(1 for _ in stream_messages(bag, topics))


@pytest.mark.parametrize("fs, nperseg", [(1024.0, 2**15), (64.0, 256)])
def test_the_kernel_on_its_grid_gives_the_bin_by_bin_expected_welch_estimate(fs, nperseg):
    """WelchKernel (the model once, on the kernel's grid) against expected_welch_psd (the model at every f - v)."""
    from offline_opt.analysis.welch_expected import WelchKernel, expected_welch_psd

    def psd(f):  # a sharp peak and a steep slope, where the window's smoothing matters
        f = np.asarray(f, float)
        return 1e-12 / (1 + ((f - 0.2) / 0.01) ** 2) + 1e-16 * (1 + (1.0 / f) ** 4)

    df = fs / nperseg
    f_bins = np.arange(1, 400) * df
    kernel = WelchKernel(fs, nperseg, float(f_bins.max()))
    got = kernel.expected(np.vstack([psd(kernel.grid_hz), 2 * psd(kernel.grid_hz)]), f_bins)
    ref = expected_welch_psd(psd, fs, nperseg, f_bins)
    assert np.allclose(got[0], ref, rtol=1e-12, atol=0) and np.allclose(got[1], 2 * ref, rtol=1e-12, atol=0)
    with pytest.raises(ValueError, match="beyond the kernel's grid"):
        kernel.expected(psd(kernel.grid_hz), [f_bins.max() + 20 * df])
