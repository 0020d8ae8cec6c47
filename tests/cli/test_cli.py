"""`etiso models`: the JSON summary, the plots, and bad input rejected with exit code 2."""
import json
import subprocess

import pytest
import yaml

from offline_opt.models.configuration import CONFIG_DIR

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["omnisens", "brs_t360"])
def test_models_json_and_plots(etiso, env, tmp_path, name):
    out = tmp_path / "plots"
    res = subprocess.run(etiso + ["models", name, "--json", "--plot", str(out)], capture_output=True, text=True,
                         env=env, timeout=600)
    assert res.returncode == 0, res.stderr
    s = json.loads(res.stdout)
    modes = s["isi"]["modes_hz"]
    assert modes == sorted(modes) and modes[0] == pytest.approx(1.105, abs=1e-3)
    assert s["plant"]["inputs"] == ["w_theta_dist", "w_theta_sens", "w_theta_disp", "w_x_dist", "w_x_sens",
                                    "w_x_disp", "u1", "u2", "u3", "u4"]
    assert s["plant"]["outputs"] == ["z1", "z2", "y1", "y2", "y3", "y4"]
    assert s["plant"]["states"] > 20 and s["plant"]["stable"]
    assert set(s["fits"]) >= {"g_x", "g_theta", "eta_theta_sens", "eta_x_sens", "hoqi", "W_theta", "W_x"}
    assert all(0 <= v <= 1.0 for v in s["fits"].values()) and s["fits_units"].startswith("worst error in dB")
    # xi over the three bands, and the ground the fits follow, as the issue asks them in the JSON
    assert set(s["xi_band_rms"]) == {"x", "theta"} and set(s["xi_band_rms"]["x"]) == {"0.01-0.1", "0.1-0.5", "0.5-5"}
    assert s["xi_kind"] == "coupled ISI"
    g = s["ground_asd"]
    assert len(g["freq_hz"]) == len(g["x_m"]) == len(g["theta_rad"]) > 50 and g["freq_hz"][0] == pytest.approx(0.01)
    for png in ("xi_decomposition.png", "fits.png", "ground.png"):
        data = (out / png).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    # A second run into the same folder refuses to overwrite, and says so.
    again = subprocess.run(etiso + ["models", name, "--plot", str(out)], capture_output=True, text=True, env=env,
                           timeout=120)
    assert again.returncode == 2 and "already exist" in again.stderr and "--force" in again.stderr


def _mutate(data: dict, dotted: str, value):
    keys = dotted.split(".")
    node = data
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    last = keys[-1]
    if value is _DELETE:
        del node[last]
    elif isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


_DELETE = object()

BAD = [
    # (base config, dotted key, new value, words the message must hold)
    ("omnisens", "colour", 1.0, ["colour", "unknown key"]),
    ("omnisens", "isi.k_yy", 1.37e4, ["isi.k_yy", "unknown key"]),
    ("omnisens", "isi.m_u", _DELETE, ["isi.m_u", "missing"]),
    ("omnisens", "isi.m_u", -415.35, ["isi.m_u", "> 0"]),
    ("omnisens", "isi.k_xx", 0.0, ["isi.k_xx", "> 0"]),
    ("omnisens", "isi.k_zz", 10.0, ["isi.k_zz", "topple"]),
    ("omnisens", "sensors.reference_mass.m", 0.0, ["sensors.reference_mass.m", "> 0"]),
    ("omnisens", "isi.J_yy", "72.4e0x", ["isi.J_yy", "expected a number"]),
    ("brs_t360", "sensors.t360.accel_asd_nm_s2.1", float("nan"), ["sensors.t360.accel_asd_nm_s2[1]", "finite"]),
    ("brs_t360", "sensors.t360.accel_asd_nm_s2.2", 0.0, ["sensors.t360.accel_asd_nm_s2[2]", "> 0"]),
    ("brs_t360", "sensors.t360.accel_asd_nm_s2.0", -0.5, ["sensors.t360.accel_asd_nm_s2[0]", "> 0"]),
    ("brs_t360", "sensors.brs", _DELETE, ["sensors.brs", "missing"]),
    ("omnisens", "ground.site", "moon", ["ground.site", "sos_enattos"]),
    ("omnisens", "ground.sources.site", "from memory", ["ground.sources.site", "checked:"]),
    ("omnisens", "isi.sources.m_u", _DELETE, ["isi.sources.m_u", "missing"]),
    ("omnisens", "fit.band_hz", [10.0, 1.0], ["fit.band_hz"]),
]


@pytest.mark.parametrize("base,key,value,words", BAD, ids=[b[1] + ("=del" if b[2] is _DELETE else "") for b in BAD])
def test_bad_config_is_rejected(etiso, env, tmp_path, base, key, value, words):
    data = yaml.safe_load((CONFIG_DIR / f"{base}.yaml").read_text())
    _mutate(data, key, value)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    res = subprocess.run(etiso + ["models", str(path), "--json"], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert res.stdout == ""
    assert str(path) in res.stderr
    for w in words:
        assert w in res.stderr, res.stderr


@pytest.mark.parametrize("content", ["", "- a\n- b\n", "isi: [unclosed\n"])
def test_unreadable_config_files(etiso, env, tmp_path, content):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    res = subprocess.run(etiso + ["models", str(path)], capture_output=True, text=True, env=env, timeout=60)
    assert res.returncode == 2 and str(path) in res.stderr and "Traceback" not in res.stderr


def test_missing_config_file(etiso, env, tmp_path):
    res = subprocess.run(etiso + ["models", str(tmp_path / "none.yaml")], capture_output=True, text=True, env=env,
                         timeout=60)
    assert res.returncode == 2 and "none.yaml" in res.stderr and "cannot read" in res.stderr


def test_every_command_prints_its_help(etiso, env):
    # argparse %-formats each help line: a bare '%' in one breaks `etiso --help` as a whole
    top = subprocess.run(etiso + ["--help"], capture_output=True, text=True, env=env, timeout=60)
    assert top.returncode == 0, top.stderr
    commands = top.stdout.split("{", 1)[1].split("}", 1)[0].split(",")
    assert {"models", "optimize", "sweep", "analyze", "sim", "replay"} <= set(commands)
    for command in commands:
        res = subprocess.run(etiso + [command, "--help"], capture_output=True, text=True, env=env, timeout=60)
        assert res.returncode == 0 and "usage: etiso " + command in res.stdout, (command, res.stderr)


def test_every_option_has_a_help_line_and_shows_its_default():
    import argparse

    from offline_opt.cli import build_parser

    def parsers(parser, name):
        yield name, parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub_name, sub in action.choices.items():
                    yield from parsers(sub, f"{name} {sub_name}")

    seen = 0
    for name, parser in parsers(build_parser(), "etiso"):
        for action in parser._actions:
            if action.help == argparse.SUPPRESS or isinstance(action, argparse._SubParsersAction):
                continue
            assert action.help, f"{name} {action.dest}: no help line"
            seen += 1
        text = parser.format_help()
        for action in parser._actions:
            if action.option_strings and isinstance(action.default, (int, float)) and action.default is not False:
                assert f"(default: {action.default})" in " ".join(text.split()), f"{name} {action.dest}"
    assert seen > 40


@pytest.mark.parametrize("node", ["controller", "omnisens_sensor", "recorder"])
def test_a_nodes_help_lists_its_parameters_and_starts_nothing(etiso, env, node):
    from et_isolation_nodes.registry import node_class

    res = subprocess.run(etiso + ["node", node, "--help"], capture_output=True, text=True, env=env, timeout=60)
    assert res.returncode == 0, res.stderr
    for key, default in node_class(node).DEFAULTS.items():
        assert f"{key} " in res.stdout and repr(default) in res.stdout, key
    assert "fs" not in node_class(node).DEFAULTS or "default 1024.0, Hz" in res.stdout


def test_an_unexpected_error_is_one_line_and_exit_1_unless_debug(monkeypatch, capsys):
    from offline_opt import cli

    def broken(args):
        raise RuntimeError("the fit diverged")

    monkeypatch.setattr(cli, "_cmd_models", broken)
    assert cli.main(["models", "omnisens"]) == 1
    err = capsys.readouterr().err
    assert err.strip() == "etiso models: failed: RuntimeError: the fit diverged (--debug for the traceback)"
    with pytest.raises(RuntimeError, match="diverged"):
        cli.main(["--debug", "models", "omnisens"])
