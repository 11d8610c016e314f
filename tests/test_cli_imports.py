"""The command line imports only what the command being run needs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "sitl_configs" / "scenarios" / "paper-exp1.toml"
HEAVY = ("scipy", "numpy", "pymavlink", "mavsdk", "zenoh", "matplotlib", "pymap3d")

PROBE = """
import json, sys
from planner import cli
try:
    code = cli.main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
print(json.dumps({"code": code, "modules": sorted(sys.modules)}), file=sys.stderr)
"""


def _imported(*argv: str) -> set[str]:
    """The top-level packages a command line imports."""
    return {m.split(".")[0] for m in _modules(*argv)}


def _modules(*argv: str) -> set[str]:
    """Every module (dotted name) a command line imports."""
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, *argv],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    report = json.loads(proc.stderr.strip().splitlines()[-1])
    assert report["code"] == 0, proc.stderr
    return set(report["modules"])


def test_help_imports_no_library_of_any_command():
    assert not _imported("--help") & set(HEAVY)


@pytest.mark.parametrize("command", ["plan", "node", "upload", "preview", "experiments"])
def test_a_commands_help_imports_only_what_it_needs(command):
    got = _imported(command, "--help")
    assert not got & {"mavsdk", "zenoh", "matplotlib"}, sorted(got & set(HEAVY))


@pytest.mark.parametrize("name", ["paper-exp1", "altitude-exp3", "localise-19"])
def test_check_needs_no_optimiser_no_transport_and_no_plotting(name):
    """``parallax check`` assigns and rotates with the core's own ports of scipy's
    assignment and bounded minimum (``tests/test_assignment.py``)."""
    modules = _modules("check", str(SCENARIO.with_name(f"{name}.toml")))
    got = {m.split(".")[0] for m in modules}
    assert "numpy" in got  # it did run
    assert not got & {"pymavlink", "mavsdk", "zenoh", "matplotlib"}, sorted(got & set(HEAVY))
    assert not {m for m in modules if m.startswith("scipy.optimize")}


def test_every_command_configures_its_parser():
    from planner.cli import COMMANDS, build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name in COMMANDS:
        assert sub.choices[name].get_default("func") is not None, name
