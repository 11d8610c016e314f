"""The node's configuration: file and flags, strictly checked, naming the field."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from planner.cli import build_parser
from planner.commands.node import options_from_args, read_key, read_node_config
from planner.errors import ScenarioError

SCENARIO = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios" / "paper-exp1.toml"


def _args(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["node", *argv])


def test_flags_make_options():
    path, opts = options_from_args(
        _args(
            "--scenario",
            str(SCENARIO),
            "--id",
            "3",
            "--connect",
            "tcp/127.0.0.1:7401",
            "--round-timeout",
            "1.5",
            "--objective",
            "crlb",
        )
    )
    assert path == SCENARIO
    assert (opts.node_id, opts.connect, opts.round_timeout_s, opts.objective) == (
        3,
        ("tcp/127.0.0.1:7401",),
        1.5,
        "crlb",
    )
    assert opts.listen == ("tcp/127.0.0.1:0",)  # loopback by default
    assert opts.key is None


def test_config_file_with_flags_overriding(tmp_path):
    key = tmp_path / "mission.key"
    key.write_text("ab" * 32)
    cfg = tmp_path / "node.toml"
    cfg.write_text(
        f'scenario = "{SCENARIO}"\nid = 2\nlisten = ["tcp/127.0.0.1:7402"]\n'
        'key_file = "mission.key"\nround_timeout_s = 3\npeer_timeout_s = 4.5\n'
    )
    _, opts = options_from_args(_args("--config", str(cfg), "--round-timeout", "0.5"))
    assert opts.node_id == 2 and opts.listen == ("tcp/127.0.0.1:7402",)
    assert opts.round_timeout_s == 0.5 and opts.peer_timeout_s == 4.5
    assert opts.key == bytes.fromhex("ab" * 32)  # key_file relative to the config file


@pytest.mark.parametrize(
    ("text", "field", "reason"),
    [
        ("id = 2\nscenari = 'x'\n", "scenari", "unknown key"),
        ("id = '2'\n", "id", "must be an integer"),
        ("id = true\n", "id", "must be an integer"),
        ("id = 2\nlisten = 'tcp/127.0.0.1:1'\n", "listen", "must be an array of strings"),
        ("id = 2\nconnect = [7]\n", "connect[0]", "must be a string"),
        ("id = 2\nround_timeout_s = 'fast'\n", "round_timeout_s", "must be a number"),
        ("id = [", None, "not valid TOML"),
    ],
)
def test_bad_node_config_names_the_field(tmp_path, text, field, reason):
    cfg = tmp_path / "node.toml"
    cfg.write_text(text)
    with pytest.raises(ScenarioError) as info:
        read_node_config(cfg)
    if field is not None:
        assert info.value.field == field
    assert reason in info.value.reason


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (("--id", "1"), "--scenario"),
        (("--scenario", str(SCENARIO)), "--id"),
        (("--scenario", str(SCENARIO), "--id", "1", "--round-timeout", "0"), "round_timeout_s"),
        (("--scenario", str(SCENARIO), "--id", "1", "--link-loss", "1.0"), "link_loss"),
        (("--scenario", str(SCENARIO), "--id", "1", "--round-period", "-1"), "round_period_s"),
    ],
)
def test_bad_flags_name_the_field(argv, field):
    with pytest.raises(ScenarioError) as info:
        options_from_args(_args(*argv))
    assert info.value.field == field


def test_mission_key_must_be_long_hex(tmp_path, monkeypatch):
    monkeypatch.delenv("PARALLAX_MISSION_KEY", raising=False)
    assert read_key(None) is None
    bad = tmp_path / "k"
    bad.write_text("not hex")
    with pytest.raises(ScenarioError, match="hexadecimal"):
        read_key(bad)
    bad.write_text("abcd")
    with pytest.raises(ScenarioError, match="≥ 16 bytes"):
        read_key(bad)
    monkeypatch.setenv("PARALLAX_MISSION_KEY", "01" * 16)
    assert read_key(None) == b"\x01" * 16


def test_unknown_node_id_is_refused(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "planner.cli",
            "node",
            "--scenario",
            str(SCENARIO),
            "--id",
            "42",
            "--state-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2
    assert "--id: UAV 42 is not in the scenario" in proc.stderr


@pytest.mark.parametrize(
    "extra",
    [
        ["--allow-non-loopback"],
        ["--allow-non-loopback", "--connect", "tcp/10.0.0.2:7447"],
        ["--zenoh-config", "field.json5"],
    ],
    ids=str,
)
def test_beyond_loopback_a_node_needs_a_key_or_insecure(tmp_path, monkeypatch, extra):
    monkeypatch.delenv("PARALLAX_MISSION_KEY", raising=False)
    base = ["--scenario", str(SCENARIO), "--id", "1", *extra]
    with pytest.raises(ScenarioError) as err:
        options_from_args(_args(*base))
    assert err.value.field == "--key-file" and "--insecure" in str(err.value)
    _, opts = options_from_args(_args(*base, "--insecure"))
    assert opts.key is None
    key = tmp_path / "mission.key"
    key.write_text("cd" * 32)
    _, opts = options_from_args(_args(*base, "--key-file", str(key)))
    assert opts.key == bytes.fromhex("cd" * 32)


def test_on_loopback_a_node_runs_without_a_key():
    _, opts = options_from_args(
        _args("--scenario", str(SCENARIO), "--id", "1", "--connect", "tcp/127.0.0.1:7447")
    )
    assert opts.key is None


def test_the_refusal_is_one_line_and_exit_2(tmp_path):
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "PARALLAX_MISSION_KEY"}
    cmd = [sys.executable, "-m", "planner.cli", "node", "--scenario", str(SCENARIO), "--id", "1"]
    got = subprocess.run(
        [*cmd, "--allow-non-loopback"],
        check=False,
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert got.returncode == 2
    lines = got.stderr.strip().splitlines()
    assert len(lines) == 1 and "--insecure" in lines[0], got.stderr
