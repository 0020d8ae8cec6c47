"""Every `etiso` line of the README is accepted by the command's own parser, and every command is shown.

The README drifts when an option is renamed; this reads each fenced line that starts with `etiso` (its
trailing comment cut) and parses it with offline_opt.cli.build_parser, as `etiso` would.  Running them is
left to each command's own tests, which run them for real with short durations: models (test_cli),
ground-asd (models/test_ground), optimize (test_optimize_cli), sweep and siso-mimo (test_order_sweep),
sim, replay and analyze (nodes/test_ros_graph, analysis/test_analysis), node (test_faults), bag repair
(analysis/test_bag_repair).
"""
import shlex

import pytest

from offline_opt.cli import build_parser
from tests.conftest import ROOT


def readme_commands() -> list[str]:
    lines, fenced = [], False
    for line in (ROOT / "README.md").read_text().splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if fenced and line.startswith("etiso "):
            lines.append(line.split("  #")[0].split(" # ")[0].strip())
    return lines


COMMANDS = readme_commands()


def test_the_readme_shows_every_command():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    shown = {shlex.split(line)[1] for line in COMMANDS}
    assert len(COMMANDS) >= 10
    assert set(sub.choices) - shown <= {"bag"}, set(sub.choices) - shown  # bag repair is shown in its paragraph
    assert "etiso bag repair BAG" in (ROOT / "README.md").read_text()


@pytest.mark.parametrize("line", COMMANDS)
def test_a_readme_line_parses(line):
    argv = shlex.split(line)[1:]
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse's way of saying no
        pytest.fail(f"README: `{line}` is refused by the parser (exit {exc.code})")
    assert args.command == argv[0]


def _short(line: str, scratch, obspy_data, nominal, scheduler=lambda: None) -> list[str]:
    """A README line made short and concrete: one start (siso-mimo and the redesign: as written), 2 s runs, the placeholders
    given real files and, for tcp://SCHEDULER:8786, the address of a real Dask scheduler (``scheduler()``)."""
    argv = shlex.split(line)[1:]
    out, dirs = [], iter(range(100))
    for i, a in enumerate(argv):
        prev = argv[i - 1] if i else ""
        if prev == "--starts" and argv[0] != "siso-mimo" and not (argv[0] == "optimize" and "--start" in argv):
            # (siso-mimo keeps the README's 4: one start finds no feasible SISO design for OmniSens; so does the
            # redesign's optimize: on the plant measured from these 40 s bags, the warm start alone meets no
            # gamma_theta = 10 design, 4 starts do)
            a = "1"
        elif prev == "--duration":
            if "--excite" in argv or "--huddle" in argv:
                a = "40"  # five sweeps of 8 s (below), or five Welch segments of 8 s
            elif "bags/omnisens_run" in argv or "bags/verify" in argv:
                a = "70"  # the analysed bags: the analysis asks for 68 s
            else:
                a = "2"
        elif a == "FILE.mseed":
            a = str(obspy_data / "IUANMO.seed")
        elif a == "FILE.xml":
            a = str(obspy_data / "IUANMO.xml")
        elif a == "DIR":
            a = str(scratch / f"dir_{argv[0]}_{argv[1]}_{next(dirs)}")
        elif a == "F" and prev == "--filters":
            a = str(nominal[argv[1]])
        elif prev == "--params-file":
            a = str(ROOT / a)
        elif prev == "--scheduler":
            a = scheduler()
        out.append(a)
    if argv[0] == "sweep":
        out += ["--tol", "1.0"]  # one round past the start: the line runs, the study is not the test's
    if "--excite" in argv:
        out += ["--excite-period", "8"]
    if argv[0] in ("identify", "redesign"):
        out += ["--settle-s", "8"]  # the closed loop damps the platform's modes: one 8 s period is left out
    if argv[0] in ("huddle", "redesign"):
        out += ["--segment-s", "8"]
    if "realtime" in argv:
        out += ["--max-lag", "60"]  # a loaded machine may not keep up at 1024 Hz: not what this checks
    return out


@pytest.mark.slow
@pytest.mark.ros
def test_every_readme_line_runs(tmp_path, etiso, ros_env, obspy_data, nominal_filters, request):
    """The README's commands, in its order, in a scratch folder (each line's outputs are the next ones'
    inputs: the design, then the bag, then its analysis and replay), made short: every one exits 0 without
    a traceback, and what it says it writes is there.  The controller node is started, seen active, and
    stopped with SIGINT."""
    import signal
    import subprocess
    import time

    made = []
    for line in COMMANDS:
        argv = _short(line, tmp_path, obspy_data, nominal_filters, lambda: request.getfixturevalue("dask_scheduler"))
        if argv[0] == "node":
            proc = subprocess.Popen(etiso + argv, cwd=tmp_path, env=ros_env, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True)
            seen, deadline = [], time.monotonic() + 120
            while time.monotonic() < deadline:
                text = proc.stdout.readline()
                if not text:
                    break
                seen.append(text)
                if "active" in text:
                    break
            proc.send_signal(signal.SIGINT)
            rest, _ = proc.communicate(timeout=60)
            out = "".join(seen) + rest
            assert any("active" in s for s in seen), (line, out[-2000:])
            assert "Traceback" not in out and proc.returncode in (0, 130, -signal.SIGINT), (line, out[-2000:])
            continue
        res = subprocess.run(etiso + argv, cwd=tmp_path, env=ros_env, capture_output=True, text=True,
                             timeout=1200)
        assert res.returncode == 0, (line, argv, res.stderr[-3000:])
        assert "Traceback" not in res.stderr, (line, res.stderr[-3000:])
        if "--out" in argv:
            made.append(tmp_path / argv[argv.index("--out") + 1])
        if "--bag" in argv:
            made.append(tmp_path / argv[argv.index("--bag") + 1] / "metadata.yaml")
    for path in made:
        assert path.exists(), path
    assert (tmp_path / "out/omnisens/filters.json").exists() and (tmp_path / "out/analysis/omnisens/asd.json").exists()
    # the design studies' results, checked as their own tests would (tests/synthesis/test_order_sweep.py)
    import json

    from tests.synthesis.test_order_sweep import check_siso_mimo_json, check_sweep_json

    sweeps = sorted(tmp_path.glob("sweep_*.json"))
    assert [p.name for p in sweeps] == ["sweep_brs_t360.json", "sweep_omnisens.json"]
    for p in sweeps:
        check_sweep_json(json.loads(p.read_text()))
    studies = sorted(tmp_path.glob("dir_siso-mimo_*"))
    assert len(studies) == 2
    for d in studies:
        check_siso_mimo_json(json.loads((d / "siso_mimo.json").read_text()), d)
