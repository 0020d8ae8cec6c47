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
