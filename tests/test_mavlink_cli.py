"""``parallax upload`` against a ``parallax mock-vehicle``, both as OS processes."""

from __future__ import annotations

import json
import re
import select
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

PARALLAX = [sys.executable, "-m", "planner.cli"]
SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"


@contextmanager
def mock_process(*args: str) -> Iterator[tuple[str, subprocess.Popen]]:
    """Start ``parallax mock-vehicle`` on a free port; yield (client URL, process)."""
    proc = subprocess.Popen(
        [*PARALLAX, "mock-vehicle", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 15.0)
        line = proc.stdout.readline() if ready else ""
        found = re.search(r"connect with (\S+)\)", line)
        assert found, f"mock did not start: {line!r}"
        yield found.group(1), proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        proc.stdout.close()


def upload(url: str, plan, *extra: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*PARALLAX, "upload", "--vehicle", url, "--plan", str(plan), *extra],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


FAST = ("--count-timeout", "0.3", "--item-timeout", "0.1", "--timeout", "5")


@pytest.mark.parametrize(
    ("listen", "autopilot", "backend"),
    [
        ("udpin:127.0.0.1:0", "ardupilot", "pymavlink"),
        ("tcpin:127.0.0.1:0", "px4", "pymavlink"),
        ("udpin:127.0.0.1:0", "px4", "mavsdk"),
    ],
)
def test_upload_end_to_end(plan_file, tmp_path, listen, autopilot, backend) -> None:
    plan = plan_file()
    qgc = tmp_path / "uav3.plan"
    with mock_process("--listen", listen, "--autopilot", autopilot, "--lose-requests", "0.3") as (
        url,
        _,
    ):
        r = upload(url, plan, "--id", "3", "--backend", backend, "--qgc", str(qgc), *FAST)
    assert r.returncode == 0, r.stderr
    assert "3 items uploaded and read back identical" in r.stdout
    assert f"({autopilot})" in r.stdout
    assert json.loads(qgc.read_text())["fileType"] == "Plan"


def test_nack_gives_non_zero_exit_naming_the_result(plan_file) -> None:
    with mock_process("--listen", "udpin:127.0.0.1:0", "--nack", "MAV_MISSION_NO_SPACE") as (
        url,
        _,
    ):
        r = upload(url, plan_file(), "--id", "1", *FAST)
    assert r.returncode == 1
    assert "MAV_MISSION_NO_SPACE" in r.stderr


def test_silent_vehicle_gives_timeout(plan_file) -> None:
    """The flags reach the protocol's timers: 0.3 s count timeout x (2 retries + 1)."""
    with mock_process("--listen", "udpin:127.0.0.1:0", "--no-answer") as (url, _):
        r = upload(url, plan_file(), "--id", "1", "--retries", "2", *FAST)
    assert r.returncode == 1
    assert "timed out after 0.90 s" in r.stderr and "MISSION_REQUEST" in r.stderr
    assert "2 retries" in r.stderr


def test_no_vehicle(plan_file) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = upload(f"udpout:127.0.0.1:{port}", plan_file(), "--id", "1", "--timeout", "1")
    assert r.returncode == 1
    assert "heartbeat" in r.stderr


def test_bad_plan_names_the_field(plan_file, plan_uav) -> None:
    bad = plan_uav(1, (10.0, 10.0, 50.0))
    bad["sigma_rad"] = "big"
    path = plan_file(
        {"origin": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}, "uavs": [bad]}
    )
    r = upload("udpout:127.0.0.1:9", path, "--id", "1")
    assert r.returncode == 2
    assert "uavs[0].sigma_rad" in r.stderr


def test_unknown_uav_and_bad_url(plan_file) -> None:
    r = upload("udpout:127.0.0.1:9", plan_file(), "--id", "42")
    assert r.returncode == 2 and "no UAV with id 42" in r.stderr
    r = upload("bogus:thing", plan_file(), "--id", "1")  # bad input: status 2, one line
    assert r.returncode == 2 and "--vehicle" in r.stderr and "unknown pymavlink scheme" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_mock_vehicle_stops_cleanly_on_sigint() -> None:
    with mock_process("--listen", "tcpin:127.0.0.1:0", "--autopilot", "ardupilot") as (_, proc):
        proc.send_signal(signal.SIGINT)
        assert proc.wait(5) == 0
        assert "stopped" in proc.stdout.read()


def test_mock_vehicle_rejects_bad_arguments() -> None:
    r = subprocess.run(
        [*PARALLAX, "mock-vehicle", "--listen", "udpin:127.0.0.1:0", "--lose-items", "1.5"],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert r.returncode == 2 and "--lose-items" in r.stderr
    r = subprocess.run(
        [*PARALLAX, "mock-vehicle", "--listen", "tcp:127.0.0.1:5"],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert r.returncode == 2 and "listens" in r.stderr  # the error goes to stderr


@pytest.mark.parametrize("command", ["check", "plan"])
def test_plan_json_of_a_shipped_scenario_uploads(tmp_path, command) -> None:
    """`parallax plan --json` (top-level uavs) and `parallax check --json` (paper_optimum)."""
    plan = tmp_path / f"{command}.json"
    r = subprocess.run(
        [*PARALLAX, command, str(SCENARIOS / "altitude-exp1.toml"), "--json", str(plan)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    with mock_process("--listen", "udpin:127.0.0.1:0", "--autopilot", "ardupilot") as (url, _):
        r = upload(url, plan, "--id", "6", "--altitude-frame", "amsl", *FAST)
    assert r.returncode == 0, r.stderr
    assert "MAV_FRAME_GLOBAL " in r.stdout  # AMSL frame, as read back from ArduPilot
