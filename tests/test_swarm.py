"""The local formation demo and the ground-station preview, run as a user runs them.

``--position vehicle`` is tested where it acts: in process
(``test_node.test_nodes_plan_from_their_vehicles_own_positions``), its flag reaching
every node (``test_swarm_result``), over Zenoh and real autopilots (``test_sitl_ardupilot``).
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO

import numpy as np
import pytest
from nodeharness import ROOT, SCENARIOS

pytestmark = pytest.mark.slow

PLAN_FIELDS = {
    "objective",
    "converged",
    "rounds",
    "disagreement",
    "x",
    "gdop_m",
    "gdop_bound_m",
    "target_enu_m",
    "layer_axis",
    "error_model",
    "uavs",
}
UAV_FIELDS = {"id", "layer", "enu_m", "lat_deg", "lon_deg", "alt_m", "sigma_rad"}


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "planner.cli", *args]


def _read_until(stream: IO[str], pattern: str, timeout: float) -> re.Match[str] | None:
    """Read lines of ``stream`` until one matches ``pattern`` (the demo prints every second)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = stream.readline()
        if not line:
            return None
        if m := re.search(pattern, line):
            return m
    return None


def _children_of_logs(workdir: Path) -> int:
    return len(list((workdir / "logs").glob("*.log")))


def test_swarm_experiment_3_verifies_every_mission(tmp_path):
    out = tmp_path / "swarm.json"
    workdir = tmp_path / "run"
    proc = subprocess.run(
        _cli(
            "swarm",
            str(SCENARIOS / "paper-exp3.toml"),
            "--json",
            str(out),
            "--workdir",
            str(workdir),
            "--timeout",
            "600",
        ),
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr[-4000:]
    doc = json.loads(out.read_text())
    assert set(doc) >= PLAN_FIELDS
    assert len(doc["uavs"]) == 19 and all(set(u) >= UAV_FIELDS for u in doc["uavs"])
    np.testing.assert_allclose(doc["x"][0::2], [577.35, 1000.0, 1618.03], atol=0.01)
    assert len(doc["vehicles"]) == 19
    assert all(v["verified"] and v["exit_code"] == 0 for v in doc["vehicles"])
    assert {v["autopilot"] for v in doc["vehicles"]} == {"ardupilot", "px4"}
    assert doc["timings"]["joined_to_committed_s"] > 0
    assert doc["traffic"]["bytes_per_node_per_round"] > 0
    assert _children_of_logs(workdir) == 38  # 19 nodes and 19 mock vehicles were started
    assert "every mission verified" in proc.stdout
    key = workdir / "mission.key"  # signed by default, with a key of this run's own
    assert len(bytes.fromhex(key.read_text())) == 32 and key.stat().st_mode & 0o077 == 0
    # every node stored the same plan, and it is the one reported
    for uid in range(1, 20):
        stored = json.loads((workdir / "state" / f"paper-exp3-uav{uid}-plan.json").read_text())
        assert stored["x"] == doc["x"]


def test_preview_against_a_running_swarm_writes_pictures_and_qgc_plans(tmp_path):
    workdir = tmp_path / "run"
    swarm = subprocess.Popen(
        _cli(
            "swarm",
            str(SCENARIOS / "altitude-exp1.toml"),
            "--workdir",
            str(workdir),
            "--linger",
            "120",
            "--timeout",
            "300",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        m = _read_until(swarm.stderr, r"Zenoh seed (tcp/127\.0\.0\.1:\d+)", 120.0)
        assert m is not None
        seed = m.group(1)
        out = tmp_path / "preview"
        preview = subprocess.run(
            _cli(
                "preview",
                "--scenario",
                str(SCENARIOS / "altitude-exp1.toml"),
                "--connect",
                seed,
                "--out",
                str(out),
                "--timeout",
                "240",
            ),
            capture_output=True,
            text=True,
            timeout=300,
            cwd=ROOT,
            check=False,
        )
        assert preview.returncode == 0, preview.stdout + preview.stderr
        assert "local cost [m]" in preview.stdout and "network GDOP" in preview.stdout
        for name in (
            "formation-3d.png",
            "formation-top.png",
            "formation-side.png",
            "consensus.png",
        ):
            assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        plan = json.loads((out / "plan.json").read_text())
        stored = json.loads((workdir / "state" / "altitude-exp1-uav1-plan.json").read_text())
        assert plan["x"] == stored["x"]
        for uid in range(1, 7):
            qgc = json.loads((out / f"uav{uid}.plan").read_text())
            assert qgc["fileType"] == "Plan" and len(qgc["mission"]["items"]) == 3
            # the vehicle's own home, as reported by the node, not a guess
            assert qgc["mission"]["plannedHomePosition"][2] == pytest.approx(
                plan["origin"]["alt_m"], abs=0.01
            )
        # the demo has seen every mission verified and now lingers: end it as a user would
        assert _read_until(swarm.stderr, r"formation stays up", 240.0) is not None
    finally:
        if swarm.poll() is None:
            swarm.send_signal(signal.SIGINT)
        try:
            rest, err = swarm.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            swarm.kill()
            rest, err = swarm.communicate()
    assert swarm.returncode == 0, rest + err[-3000:]
    assert "every mission verified" in rest


def test_preview_offline_from_a_plan_file(tmp_path):
    check = tmp_path / "check.json"
    subprocess.run(
        _cli("check", str(SCENARIOS / "paper-exp2.toml"), "--json", str(check)),
        check=True,
        capture_output=True,
        cwd=ROOT,
        timeout=120,
    )
    plan_file = check  # the check report's paper optimum is a plan the preview reads
    out = tmp_path / "pictures"
    proc = subprocess.run(
        _cli(
            "preview",
            "--scenario",
            str(SCENARIOS / "paper-exp2.toml"),
            "--plan",
            str(plan_file),
            "--out",
            str(out),
        ),
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert (out / "formation-top.png").stat().st_size > 10_000
    assert len(list(out.glob("uav*.plan"))) == 9
