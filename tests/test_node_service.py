"""The node as a service: sd_notify readiness, status, watchdog and stopping over a fake
``$NOTIFY_SOCKET``; logs for journald and as JSON lines; its endpoints logged; its exit
codes; a vehicle URL refused as bad input before anything opens.

One ``parallax node`` process whose peers never come: it opens its mesh (READY=1),
waits for them, pings the watchdog, and stops on SIGTERM (STOPPING=1, status 1: it
committed nothing).
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planner.runtime.node.logs import JournalFormatter, JsonFormatter, listening_endpoints
from planner.runtime.node.systemd import Notifier

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "sitl_configs" / "scenarios" / "paper-exp1.toml"
PARALLAX = [sys.executable, "-m", "planner.cli"]


class FakeSystemd:
    """A Unix datagram socket standing for systemd's notify socket."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.messages: list[dict[str, str]] = []

    def wait_for(self, key: str, timeout_s: float) -> dict[str, str] | None:
        """The first message (from now or before) with ``key``; None after ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while True:
            for m in self.messages:
                if key in m:
                    return m
            left = end - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                return None
            self.messages.append(dict(line.split("=", 1) for line in data.decode().splitlines()))

    def close(self) -> None:
        self.sock.close()


def start_node(tmp_path: Path, env: dict[str, str], *extra: str) -> subprocess.Popen:
    with (tmp_path / "node.log").open("w") as log:
        return subprocess.Popen(
            [
                *PARALLAX,
                "node",
                "--scenario",
                str(SCENARIO),
                "--id",
                "1",
                "--state-dir",
                str(tmp_path / "state"),
                "--join-timeout",
                "120",
                *extra,
            ],
            stdout=subprocess.DEVNULL,
            stderr=log,
            env={**os.environ, **env},
        )


def stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait(10)


@pytest.mark.slow
def test_a_node_under_systemd_notifies_ready_status_watchdog_and_stopping(tmp_path) -> None:
    systemd = FakeSystemd(tmp_path / "notify.sock")
    proc = start_node(
        tmp_path,
        {"NOTIFY_SOCKET": str(systemd.path), "WATCHDOG_USEC": "400000"},
        "--log-format",
        "journal",
    )
    try:
        ready = systemd.wait_for("READY", 60.0)
        assert ready is not None, (tmp_path / "node.log").read_text()
        assert ready["READY"] == "1" and ready["STATUS"].startswith("joining")
        first = len(systemd.messages)
        # the watchdog: WATCHDOG=1 again and again, every half period (0.2 s)
        pings = 0
        while pings < 3:
            got = systemd.wait_for("WATCHDOG", 10.0)
            assert got is not None
            systemd.messages.remove(got)
            pings += 1
        assert first >= 1
        code = stop(proc)
        stopping = systemd.wait_for("STOPPING", 10.0)
    finally:
        stop(proc)
        systemd.close()
    assert stopping is not None and stopping["STOPPING"] == "1"
    assert code == 1  # stopped before committing: a failure
    lines = (tmp_path / "node.log").read_text().splitlines()
    assert lines and all(re.match(r"^<\d>uav1 (INFO|WARNING|ERROR) ", ln) for ln in lines), lines
    assert not any(re.search(r"\d{4}-\d\d-\d\d \d\d:\d\d", ln) for ln in lines)  # no timestamps
    listening = next(ln for ln in lines if "mesh listening on" in ln)
    assert re.search(r"\(bound tcp/127\.0\.0\.1:\d+\)", listening), listening
    assert "all 6 members joined" not in "\n".join(lines)  # stopped while joining


@pytest.mark.slow
def test_json_logs_are_one_object_a_line(tmp_path) -> None:
    proc = start_node(tmp_path, {}, "--log-format", "json")
    try:
        log = tmp_path / "node.log"
        end = time.monotonic() + 60
        while "mesh listening" not in log.read_text() and time.monotonic() < end:
            if proc.poll() is not None:
                break
            time.sleep(0.05)
    finally:
        code = stop(proc)
    docs = [json.loads(line) for line in (tmp_path / "node.log").read_text().splitlines()]
    assert code == 1
    assert all({"time", "level", "uav", "logger", "message"} <= set(d) for d in docs)
    assert any("mesh listening on tcp/127.0.0.1:0" in d["message"] for d in docs)


def test_without_notify_socket_nothing_is_sent() -> None:
    n = Notifier({})
    assert not n.active and not n.notify(READY=1) and n.sent == []
    assert Notifier({"NOTIFY_SOCKET": "@abstract"}).address == "\0abstract"
    assert Notifier({"WATCHDOG_USEC": "2000000"}).watchdog_s == 2.0
    assert Notifier({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"}).watchdog_s is None


def test_formatters() -> None:
    import logging

    rec = logging.LogRecord("parallax.node", logging.WARNING, "x", 1, "UAV %d: lost", (4,), None)
    assert JournalFormatter(4).format(rec) == "<4>uav4 WARNING UAV 4: lost"
    doc = json.loads(JsonFormatter(4).format(rec))
    assert doc["message"] == "UAV 4: lost" and doc["uav"] == 4 and doc["level"] == "WARNING"


def test_listening_endpoints_of_this_process() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert f"tcp/127.0.0.1:{port}" in listening_endpoints()


def test_help_documents_the_exit_codes() -> None:
    out = subprocess.run([*PARALLAX, "node", "--help"], capture_output=True, text=True, check=True)
    for code, words in [
        ("0", "committed a plan"),
        ("1", "runtime failure"),
        ("2", "bad input"),
        ("3", "cannot rejoin"),
    ]:
        assert re.search(rf"^\s+{code}\s+.*{words}", out.stdout, re.MULTILINE), (code, out.stdout)


@pytest.mark.parametrize(
    ("url", "words"),
    [
        ("bogus:1", "unknown pymavlink scheme"),
        ("udpin:0.0.0.0:14550", "listens on every interface"),
        ("/dev/ttyAMA0,12", "baud rate '12'"),
    ],
)
def test_a_bad_vehicle_url_is_bad_input(tmp_path, url, words) -> None:
    r = subprocess.run(
        [*PARALLAX, "node", "--scenario", str(SCENARIO), "--id", "1", "--vehicle", url],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith("parallax node: error: vehicle: ") and words in lines[0]
