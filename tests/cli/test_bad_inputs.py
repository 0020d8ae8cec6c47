"""Malformed inputs through the CLI, one table: configs, filters.json, MiniSEED, bags, arguments.

Each case builds its bad input in a fresh folder, runs `etiso` (in a process of its own, forked from one that
has imported it once: tests/forked_etiso.py), and expects exit code 2, a message naming the offending file,
key or argument, no traceback, and no output left behind that looks whole.
"""
import functools
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
OMNISENS_YAML = ROOT / "offline_opt" / "configs" / "omnisens.yaml"


def _config(tmp, text):
    p = tmp / "cfg.yaml"
    p.write_text(text)
    return p


@functools.lru_cache(maxsize=1)
def _nominal_text() -> str:
    from offline_opt.export.nominal import nominal_filters_document

    return json.dumps(nominal_filters_document("omnisens", 1024.0))


def _chain_calibration() -> dict:
    from offline_opt.export.design_files import calibration_section
    from offline_opt.models.configuration import load_configuration

    return calibration_section(load_configuration("omnisens_chain"), 1024.0)["calibration"]


def _filters(tmp, mutate):
    doc = json.loads(_nominal_text())  # a fresh copy for each case to break
    text = mutate(doc)
    p = tmp / "filters.json"
    p.write_text(text if isinstance(text, str) else json.dumps(doc))
    return p


def _sim(tmp, filters, *extra):
    return ["sim", "omnisens", "--filters", str(filters), "--duration", "1", "--bag", str(tmp / "bag"), *extra]


def _set(doc, *path_and_value):
    *path, value = path_and_value
    d = doc
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


base = OMNISENS_YAML.read_text() if OMNISENS_YAML.exists() else ""

# (id, builder(tmp) -> argv, words expected in stderr, path that must not exist afterwards (relative) or None)
CASES = [
    ("config-empty", lambda t: ["models", str(_config(t, ""))], ["cfg.yaml"], None),
    ("config-not-yaml", lambda t: ["models", str(_config(t, "isi: [unclosed"))], ["cfg.yaml"], None),
    ("config-unknown-key", lambda t: ["models", str(_config(t, base.replace("  m_u:", "  m_uu: 1.0\n  m_u:")))],
     ["m_uu"], None),
    ("config-string-float", lambda t: ["models", str(_config(t, base.replace("m_u: 415.35", "m_u: 4e2")))],
     ["m_u"], None),
    ("config-negative-mass", lambda t: ["models", str(_config(t, base.replace("m_u: 415.35", "m_u: -415.35")))],
     ["m_u"], None),
    ("config-absurd-damping", lambda t: ["models", str(_config(t, base.replace("damping_ratio: 0.005",
                                                                                "damping_ratio: 5.0")))],
     ["damping_ratio"], None),
    ("config-absurd-sensitivity", lambda t: ["models", str(_config(t, base.replace("max_sensitivity: 3.0",
                                                                                    "max_sensitivity: 0.5")))],
     ["max_sensitivity"], None),
    ("config-unknown-design-plant", lambda t: ["models", str(_config(t, base.replace(
        "design_plant: coupled", "design_plant: sideways")))], ["design_plant", "sideways"], None),
    ("config-missing-file", lambda t: ["models", str(t / "nope.yaml")], ["nope.yaml"], None),
    ("filters-empty", lambda t: _sim(t, _filters(t, lambda d: "")), ["filters.json"], "bag"),
    ("filters-truncated", lambda t: _sim(t, _filters(t, lambda d: json.dumps(d)[:200])), ["filters.json", "JSON"],
     "bag"),
    ("filters-wrong-type", lambda t: _sim(t, _filters(t, lambda d: "[1, 2, 3]")), ["top level"], "bag"),
    ("filters-nan", lambda t: _sim(t, _filters(t, lambda d: json.dumps(d).replace('"sos": [[', '"sos": [[NaN, ', 1))),
     ["filters.json"], "bag"),
    ("filters-wrong-fs", lambda t: _sim(t, _filters(t, lambda d: _set(d, "fs_hz", 2048.0))), ["fs_hz"], "bag"),
    ("filters-absurd-sections", lambda t: _sim(t, _filters(t, lambda d: _set(d, "filters", "H_x", "sos",
                                                                            [[1.0, 0, 0, 1.0, 0, 0]] * 1000))),
     ["H_x", "cap"], "bag"),
    ("filters-other-config", lambda t: _sim(t, _filters(t, lambda d: _set(d, "config", "brs_t360"))),
     ["filters.json", "'brs_t360'", "'omnisens'", "--force"], "bag"),
    # the chain's units: a design without calibration filters behind sensors that emit volts, and the reverse
    ("filters-ideal-behind-a-chain", lambda t: ["sim", "omnisens_chain", "--filters", str(_filters(t, lambda d: None)),
                                                "--duration", "1", "--force", "--bag", str(t / "bag")],
     ["filters.json", "no calibration filters", "volts", "etiso optimize omnisens_chain"], "bag"),
    ("filters-chain-on-an-ideal-run", lambda t: _sim(t, _filters(t, lambda d: _set(d, "calibration", _chain_calibration()))),
     ["filters.json", "calibration filters", "SI"], "bag"),
    ("filters-nan-in-an-unused-field", lambda t: _sim(t, _filters(t, lambda d: json.dumps(d)[:-1] + ', "order": NaN}')),
     ["filters.json", "NaN", "RFC 8259"], "bag"),
    ("filters-bad-ramp", lambda t: _sim(t, _filters(t, lambda d: _set(d, "engagement", "max_ramp_s", -1.0))),
     ["engagement.max_ramp_s"], "bag"),
    ("miniseed-empty", lambda t: ["ground-asd", str(_touch(t / "empty.mseed")), "--response",
                                  str(_touch(t / "r.xml")), "--out", str(t / "asd.json")], ["empty.mseed"], "asd.json"),
    ("miniseed-not-seed", lambda t: ["ground-asd", str(_write(t / "junk.mseed", b"not seed at all" * 100)),
                                     "--response", str(_touch(t / "r.xml")), "--out", str(t / "asd.json")],
     ["junk.mseed"], "asd.json"),
    ("bag-empty-folder", lambda t: ["analyze", str(_mkdir(t / "emptybag")), "--out", str(t / "an")],
     ["emptybag", "metadata.yaml"], "an/asd.json"),
    ("bag-not-a-folder", lambda t: ["bag", "repair", str(_touch(t / "file.mcap"))], ["not a bag folder"], None),
    ("bag-repair-nothing-readable", lambda t: ["bag", "repair", str(_bag_with(t, b"\x89MCAP0\r\n"))],
     ["no channel"], "cut/metadata.yaml"),
    ("arg-negative-duration", lambda t: ["sim", "omnisens", "--filters", str(_filters(t, lambda d: None)),
                                         "--duration", "-1", "--bag", str(t / "bag")], ["--duration"], "bag"),
    ("arg-zero-starts", lambda t: ["optimize", "omnisens", "--starts", "0", "--out", str(t / "o")], ["--starts"],
     "o/summary.json"),
    ("arg-zero-fs", lambda t: ["optimize", "omnisens", "--starts", "1", "--fs", "0", "--out", str(t / "o")], ["fs"],
     "o/summary.json"),
]


def _touch(p):
    p.write_bytes(b"")
    return p


def _write(p, data):
    p.write_bytes(data)
    return p


def _mkdir(p):
    p.mkdir()
    return p


def _bag_with(t, data):
    d = t / "cut"
    d.mkdir()
    (d / "cut.mcap").write_bytes(data)
    return d


@pytest.mark.parametrize("case_id, build, words, must_not_exist", CASES, ids=[c[0] for c in CASES])
def test_bad_input_exits_2_and_names_it(case_id, build, words, must_not_exist, forked_etiso, tmp_path):
    if case_id.startswith(("filters-", "arg-negative")):
        pytest.importorskip("rclpy", reason="etiso sim needs the ros extra")
    argv = build(tmp_path)
    res = forked_etiso.run(argv, cwd=tmp_path)
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert "Traceback" not in res.stderr, res.stderr[-2000:]
    for w in words:
        assert w in res.stderr, (w, res.stderr[-2000:])
    if must_not_exist:
        assert not (tmp_path / must_not_exist).exists()


def test_no_unsafe_parsers_in_the_code():
    """Configs through yaml.safe_load, filters through json: no pickle, eval, exec or yaml.load anywhere."""
    import re

    bad = re.compile(r"\b(pickle\.loads?|eval\(|exec\(|yaml\.load\(|yaml\.unsafe_load)")
    hits = []
    for folder in ("offline_opt", "et_isolation_nodes", "scripts"):
        for p in (ROOT / folder).rglob("*.py"):
            for i, line in enumerate(p.read_text().splitlines(), 1):
                if bad.search(line):
                    hits.append(f"{p.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, hits


