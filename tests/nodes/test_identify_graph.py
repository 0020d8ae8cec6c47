"""Integration: etiso sim --excite on real ROS 2 nodes, then etiso identify on the bags.

The graph runs a BRS-T360 platform made 10 % stiffer than the configuration (k_xx and k_zz), with the
loop closed; identify starts from the configuration and must find the graph's plant.
"""
import json
import subprocess

import numpy as np
import pytest
import yaml

from offline_opt.analysis.bag_io import read_channels
from offline_opt.models.configuration import CONFIG_DIR, load_configuration
from offline_opt.runtime.excitation import Excitation, ExcitationSpec

pytestmark = [pytest.mark.ros, pytest.mark.slow]  # about 2 min: two graph runs of 40 s (and their fits)
PERIOD_S = 8.0


@pytest.fixture(scope="module")
def stiff_bags(tmp_path_factory, nominal_filters, etiso):
    import os

    from et_isolation_nodes.domain import release_domain_id, reserve_domain_id

    pytest.importorskip("rclpy", reason="the ros extra is not installed")
    d = tmp_path_factory.mktemp("identify")
    cfg = yaml.safe_load((CONFIG_DIR / "brs_t360.yaml").read_text())
    cfg["isi"]["k_xx"] *= 1.1
    cfg["isi"]["k_zz"] *= 1.1
    (d / "stiff.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    runs, domains = {}, []
    for channel in ("force_x", "torque_y"):  # both at once: two cores
        domain = reserve_domain_id()
        domains.append(domain)
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
        cmd = etiso + ["sim", str(d / "stiff.yaml"), "--filters", str(nominal_filters["brs_t360"]), "--duration",
                       str(5 * PERIOD_S), "--bag", str(d / channel), "--excite", channel, "--excite-kind", "sweep",
                       "--excite-period", str(PERIOD_S), "--excite-amplitude", "10.0"]
        runs[channel] = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for channel, proc in runs.items():
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err[-3000:]
    for domain in domains:
        release_domain_id(domain)
    return d


def test_the_excitation_in_the_bag_is_the_seeded_one_the_plant_applied(stiff_bags):
    run = json.loads(yaml.safe_load((stiff_bags / "force_x" / "metadata.yaml").read_text())
                     ["rosbag2_bagfile_information"]["custom_data"]["et_isolation.run"])
    spec = ExcitationSpec.from_json(json.dumps(run["excitation"]))
    assert spec.channels == ("force_x",) and spec.kind == "sweep" and run["loop_closed"] is True
    recorded = read_channels(stiff_bags / "force_x", "/excitation")["force_x"]
    gen = Excitation(spec, 1024.0, run["seed"])
    assert np.array_equal(recorded, [gen.next()[0] for _ in range(recorded.size)])
    assert recorded.size == int(5 * PERIOD_S * 1024)


def test_identify_finds_the_stiffer_plant_through_the_closed_loop(stiff_bags, etiso, tmp_path):
    out = tmp_path / "id"
    res = subprocess.run(etiso + ["identify", str(stiff_bags / "force_x"), str(stiff_bags / "torque_y"),
                                  "--config", "brs_t360", "--settle-s", str(PERIOD_S), "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads((out / "identify.json").read_text())
    assert summary["loop_closed"] is True and summary["inputs"] == ["force_x", "torque_y"]
    expected = {"k_xx": 1.1, "k_zz": 1.1, "m_u": 1.0, "J_yy": 1.0, "damping_ratio": 1.0}
    for name, ratio in expected.items():
        assert summary["fit"][name]["ratio"] == pytest.approx(ratio, rel=0.02), name
    identified = load_configuration(str(out / "identified.yaml"))
    nominal = load_configuration("brs_t360")
    assert identified.isi.k_xx == pytest.approx(1.1 * nominal.isi.k_xx, rel=0.02)
    assert "force_x, torque_y" in identified.isi.sources.get("k_xx")
    assert identified.isi.sources.get("k_xx").startswith("checked: etiso identify of force_x, torque_y")
    # nothing is overwritten without --force
    again = subprocess.run(etiso + ["identify", str(stiff_bags / "force_x"), str(stiff_bags / "torque_y"),
                                    "--config", "brs_t360", "--settle-s", str(PERIOD_S), "--out", str(out)],
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "--force" in again.stderr


def test_one_excited_actuator_with_the_loop_closed_and_a_bag_without_excitation_are_refused(
        stiff_bags, etiso, tmp_path, nominal_filters, ros_env):
    one = subprocess.run(etiso + ["identify", str(stiff_bags / "force_x"), "--out", str(tmp_path / "a")],
                         capture_output=True, text=True, timeout=300)
    assert one.returncode == 2 and "two channels must be excited" in one.stderr and "Traceback" not in one.stderr
    plain = tmp_path / "plain"
    sim = subprocess.run(etiso + ["sim", "brs_t360", "--filters", str(nominal_filters["brs_t360"]), "--duration", "1",
                                  "--bag", str(plain)], env=ros_env, capture_output=True, text=True, timeout=300)
    assert sim.returncode == 0, sim.stderr[-2000:]
    res = subprocess.run(etiso + ["identify", str(plain), "--out", str(tmp_path / "b")],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "has no excitation" in res.stderr and str(plain) in res.stderr
    assert not (tmp_path / "b").exists()


def test_a_sensor_excitation_is_added_to_that_sensors_output_alone(tmp_path, nominal_filters, etiso):
    """Two open-loop OmniSens runs of one seed, one with --excite omnisens_x: their OmniSens x differ by the
    recorded excitation, and nothing else differs (the commands are not applied, so the platform is the same)."""
    import os

    from et_isolation_nodes.domain import release_domain_id, reserve_domain_id

    pytest.importorskip("rclpy", reason="the ros extra is not installed")
    bags = {}
    for name, extra in (("plain", []), ("excited", ["--excite", "omnisens_x", "--excite-amplitude", "1.0e-9"])):
        domain = reserve_domain_id()
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
        res = subprocess.run(etiso + ["sim", "omnisens", "--filters", str(nominal_filters["omnisens"]), "--duration",
                                      "2.0", "--bag", str(tmp_path / name), "--open-loop", *extra],
                             env=env, capture_output=True, text=True, timeout=300)
        release_domain_id(domain)
        assert res.returncode == 0, res.stderr[-3000:]
        bags[name] = {t: read_channels(tmp_path / name, t)
                      for t in ("/sensors/omnisens", "/sensors/hoqi", "/platform/motion")}
    e = read_channels(tmp_path / "excited", "/excitation")["omnisens_x"]
    assert e.size == 2048 and 0.5e-9 < np.std(e) < 1.5e-9
    plain, excited = bags["plain"], bags["excited"]
    assert np.allclose(excited["/sensors/omnisens"]["x"] - plain["/sensors/omnisens"]["x"], e, rtol=0, atol=1e-21)
    assert np.array_equal(excited["/sensors/omnisens"]["theta"], plain["/sensors/omnisens"]["theta"])
    for topic in ("/sensors/hoqi", "/platform/motion"):
        for ch in ("x", "theta"):
            assert np.array_equal(excited[topic][ch], plain[topic][ch]), (topic, ch)
