"""The demo's children: stopped all at once, and never outliving a killed demo."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planner.apps.processes import ChildProcess, stop_all

# On SIGTERM a child marks itself and waits until every sibling is marked too: only a
# stop that signals all of them before waiting for any lets them all exit 0.
WAITS_FOR_SIBLINGS = """
import pathlib, signal, sys, time
here, me, n = pathlib.Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
def term(*_):
    (here / f"got-{me}").touch()
    end = time.monotonic() + 30
    while len(list(here.glob("got-*"))) < n:
        if time.monotonic() > end:
            sys.exit(3)
        time.sleep(0.01)
    sys.exit(0)
signal.signal(signal.SIGTERM, term)
print("ready", flush=True)
while True:
    time.sleep(1)
"""


def _child(tmp_path: Path, name: str, args: list[str]) -> ChildProcess:
    return ChildProcess(name, [sys.executable, *args], tmp_path / f"{name}.log", dict(os.environ))


def test_stop_all_signals_every_child_before_waiting_for_any(tmp_path):
    n = 4
    kids = [
        _child(tmp_path, f"c{i}", ["-c", WAITS_FOR_SIBLINGS, str(tmp_path), str(i), str(n)])
        for i in range(n)
    ]
    for k in kids:
        assert k.readline(30.0) == "ready\n"
    assert stop_all(kids, 20.0) == [0] * n


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_children_end_when_the_parent_is_killed(tmp_path):
    parent_code = (
        "import os, sys\n"
        "from pathlib import Path\n"
        "from planner.apps.processes import ChildProcess\n"
        "c = ChildProcess('sleeper', [sys.executable, '-c', 'import time; time.sleep(120)'],"
        " Path(sys.argv[1]) / 'sleeper.log', dict(os.environ))\n"
        "print(c.pid, flush=True)\n"
        "import time; time.sleep(120)\n"
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", parent_code, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    assert parent.stdout is not None
    child = int(parent.stdout.readline())
    assert Path(f"/proc/{child}").exists()
    parent.send_signal(signal.SIGKILL)
    parent.wait(10)
    parent.stdout.close()
    end = time.monotonic() + 30
    while Path(f"/proc/{child}").exists() and time.monotonic() < end:
        time.sleep(0.05)  # polls for the event: the kernel's SIGTERM to the orphan
    alive = Path(f"/proc/{child}").exists()
    if alive:  # do not leave it behind, whatever the verdict
        os.kill(child, signal.SIGKILL)
    assert not alive, "the child outlived its SIGKILLed parent"


def test_free_loopback_ports_are_all_different():
    """Chosen one after another, each socket closed before the next, 19 ports for the
    demo's nodes came back with a repeat in CI; chosen together they cannot."""
    from links.ports import free_loopback_ports

    ports = free_loopback_ports(2000)
    assert len(set(ports)) == 2000 and all(1024 <= p <= 65535 for p in ports)


def test_a_node_that_cannot_listen_stops_the_demo_at_once(tmp_path, monkeypatch):
    """A node whose Zenoh port is taken ends before the formation joins; the demo says
    which and stops, instead of letting the others wait out their join timeout."""
    import socket

    from links import ports as portlib
    from planner.apps import swarm
    from planner.apps.swarm import SwarmOptions, run_swarm

    taken = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    busy = taken.getsockname()[1]

    def with_one_taken(n: int) -> list[int]:
        chosen = portlib.free_loopback_ports(n)
        chosen[2] = busy  # UAV 3's
        return chosen

    monkeypatch.setattr(swarm, "free_loopback_ports", with_one_taken)
    lines: list[str] = []
    scenario = Path(__file__).resolve().parents[1] / "sitl_configs/scenarios/paper-exp1.toml"
    try:
        res = run_swarm(
            scenario, SwarmOptions(timeout_s=600.0, workdir=tmp_path / "run"), show=lines.append
        )
    finally:
        taken.close()
    assert not res.ok
    assert any(
        "node 3 exited with code" in line and "before the formation joined" in line
        for line in lines
    ), lines
    assert "Address already in use" in (tmp_path / "run" / "logs" / "node3.log").read_text()
    # the others' join timeout is 300 s here: the demo did not wait for it
    assert res.timings["wall_s"] < 150
