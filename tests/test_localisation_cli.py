"""``parallax emitter`` and ``parallax swarm --emitter``: bad input is one line naming
the option, exit status 2, no traceback."""

import subprocess
import sys

import pytest
from nodeharness import ROOT, SCENARIOS

from planner.apps.emitter import parse_emitter
from planner.errors import ScenarioError

LOOP = str(SCENARIOS / "localise-19.toml")


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (
            [
                "emitter",
                "--scenario",
                str(SCENARIOS / "altitude-exp1.toml"),
                "--connect",
                "tcp/127.0.0.1:9",
            ],
            "localisation",
        ),
        (["emitter", "--scenario", LOOP, "--connect", "tcp/127.0.0.1:9", "--rate", "0"], "--rate"),
        (["emitter", "--scenario", LOOP, "--connect", "tcp/8.8.8.8:9"], "--connect"),
        (
            ["emitter", "--scenario", LOOP, "--connect", "tcp/127.0.0.1:9", "--emitter", "1,2"],
            "--emitter",
        ),
        (["swarm", str(SCENARIOS / "altitude-exp1.toml"), "--emitter", "1,2,3"], "--emitter"),
    ],
)
def test_bad_input_is_one_line_and_status_2(args, field):
    proc = subprocess.run(
        [sys.executable, "-m", "planner.cli", *args],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"error: {field}" in proc.stderr


def test_emitter_text():
    e = parse_emitter("1,2,3,20,0,0")
    assert e.enu_m == (1.0, 2.0, 3.0) and e.velocity_mps == (20.0, 0.0, 0.0) and e.moving
    assert not parse_emitter("1,2,3").moving
    for bad in ("1,2", "a,b,c", "1,2,nan", "2e6,0,0", "0,0,0,5000,0,0"):
        with pytest.raises(ScenarioError):
            parse_emitter(bad)
