"""The terminal output and the command line as a person meets them: a status redrawn in
place on a terminal and printed only on change at a bounded rate on a pipe, the time
left, help for every option with its default, --version, the exit-code table."""

from __future__ import annotations

import io
import math
import subprocess
import sys
from pathlib import Path

import pytest

from planner import __version__
from planner.apps.terminal import LiveStatus, RoundEta, eta_text
from planner.cli import COMMANDS, EXIT_CODES, build_parser, main, plain

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sitl_configs" / "scenarios"


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_on_a_pipe_only_changes_are_printed_at_a_bounded_rate():
    out, clock = io.StringIO(), Clock()
    status = LiveStatus(out, tty=False, interval_s=2.0, clock=clock)
    for k in range(100):  # 10 s of updates, ten a second, the value changing every 0.5 s
        clock.t = k * 0.1
        status.show(f"round {k // 5}")
    status.show("done")
    status.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == len(set(lines))  # no line repeated
    assert 5 <= len(lines) <= 7  # one per 2 s at most (+ the last one, held back)
    assert lines[0] == "round 0" and lines[-1] == "done"


def test_on_a_terminal_the_status_is_redrawn_in_place():
    out = io.StringIO()
    status = LiveStatus(out, tty=True)
    status.show("heard 3/6  round 4", [("1", "planning")], ("UAV", "phase"))
    status.show("heard 6/6  round 9", [("1", "verified")], ("UAV", "phase"))
    status.close()
    text = out.getvalue()
    assert "heard 6/6" in text and "verified" in text
    assert "\x1b[" in text  # cursor movement: the region is drawn over, not scrolled


def test_round_eta_from_a_geometric_decay():
    clock = Clock()
    eta = RoundEta(2000, 1e-7, 10, clock=clock)
    for t in range(0, 60, 10):  # disagreement 10^(-t/10): the tolerance at round 70
        clock.t = t * 0.01
        left = eta.rounds_left(t, 10 ** (-t / 10), 0)
    assert left == pytest.approx(70 + 10 - 50, abs=1)
    assert eta.seconds_for(50, left) == pytest.approx(left * 0.5 / 51, rel=1e-6)
    assert eta_text(75) == "about 1 min 15 s left" and eta_text(None) == "time left unknown"
    assert eta_text(math.inf) == "time left unknown"


def test_every_option_has_help_and_shows_its_default():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name in COMMANDS:
        p = sub.choices[name]
        text = p.format_help()
        for markup in ("``", ":func:", ":mod:", ":class:", ":meth:"):
            assert markup not in text, (name, markup)
        assert "exit status:" in text and "2  bad input" in text
        for action in p._actions:
            if not action.option_strings or action.option_strings[0] == "-h":
                continue
            assert action.help, (name, action.option_strings)
            shown = p._get_formatter()._get_help_string(action) or ""
            if action.default is not None and action.default is not False and action.default != []:
                assert "default" in shown, (name, action.option_strings, shown)


def test_defaults_are_in_the_help_text():
    text = " ".join(
        subprocess.run(
            [sys.executable, "-m", "planner.cli", "swarm", "--help"],
            capture_output=True,
            text=True,
            check=True,
            cwd=ROOT,
        ).stdout.split()
    )
    for flag, default in (("--timeout", "180.0"), ("--backend", "pymavlink"), ("--linger", "0.0")):
        after = text.split(flag, 2)[2] if text.count(flag) > 1 else text.split(flag, 1)[1]
        assert f"(default: {default})" in after.split(" --", 1)[0], flag


def test_version_and_the_exit_code_table(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"parallax {__version__}"
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert EXIT_CODES.splitlines()[0] in out and "1  runtime failure" in out
    doc = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    for code in ("| 0 |", "| 1 |", "| 2 |"):
        assert code in doc


def test_plain_drops_rest_markup():
    assert plain("see :func:`planner.core.dsspa.step` and ``parallax check``") == (
        "see step and parallax check"
    )


def test_plan_fail_ids_are_checked(capsys):
    scenario = str(SCENARIOS / "paper-exp1.toml")
    for spec, reason in (
        ("42:10", "UAV 42 is not in the scenario"),
        ("3:-1", "≥ 0"),
        ("x", "expected UAV:ROUND"),
    ):
        assert main(["plan", scenario, "--quiet", "--fail", spec]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--fail" in err[0] and reason in err[0], err


def test_experiments_write_into_a_folder_of_their_own():
    parser = build_parser(["experiments"])
    args = parser.parse_args(["experiments"])
    assert args.out == Path("parallax-experiments") and "docs" not in args.out.parts


def test_plan_shows_progress_with_time_left(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "planner.cli",
            "plan",
            str(SCENARIOS / "paper-exp3.toml"),
            "--link-loss",
            "0.3",
            "--seed",
            "2",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert lines and all(line.startswith("round ") for line in lines)
    assert any("left" in line for line in lines) and len(lines) == len(set(lines))
