"""The closed loop over real node processes and mock vehicles on loopback, run as a user
runs it: ``parallax swarm SCENARIO --emitter …``."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from nodeharness import ROOT, SCENARIOS

pytestmark = pytest.mark.slow


def _six(tmp_path):
    """localise-19 cut to its first two layers' six UAVs, faster vehicles, a short
    interval between re-plans (the demo's code paths, in about two minutes)."""
    text = (SCENARIOS / "localise-19.toml").read_text()
    head, rest = text.split("[[formation.layers]]", 1)
    layers = "[[formation.layers]]" + "[[formation.layers]]".join(
        rest.split("[[formation.layers]]")[:2]
    )
    layers = layers.replace("uav_ids = [4, 5, 6, 7, 8, 9]", "uav_ids = [4, 5, 6]")
    uavs = "".join(f"[[uavs]]{b}" for b in text.split("[[uavs]]")[1:7])
    tail = "[objective]" + text.split("[objective]", 1)[1]
    tail = tail.replace("replan_min_interval_s = 60.0", "replan_min_interval_s = 15.0")
    tail = tail.replace("speed_h_mps = 15.0", "speed_h_mps = 150.0")
    tail = tail.replace("speed_v_mps = 10.0", "speed_v_mps = 80.0")
    path = tmp_path / "localise-6.toml"
    path.write_text(
        head.replace('name = "localise-19"', 'name = "localise-6"')
        + layers.split("[[uavs]]")[0]
        + uavs
        + tail
    )
    return path


def test_swarm_closes_the_loop(tmp_path):
    scenario = _six(tmp_path)
    out, workdir = tmp_path / "swarm.json", tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "planner.cli",
        "swarm",
        str(scenario),
        "--emitter",
        "1600,1200,0",
        "--loop-duration",
        "75",
        "--json",
        str(out),
        "--workdir",
        str(workdir),
        "--key",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-4000:]
    doc = json.loads(out.read_text())
    loop = doc["closed_loop"]
    assert loop["ok"], loop["message"]
    errors = [r["error_m"] for r in loop["trace"]]
    assert errors[-1] < errors[0] / 3  # the error falls
    assert loop["final_error_m"] < 3 * loop["final_sqrt_trace_m"]
    assert loop["replans"] and all(r["gain"] >= 0.10 for r in loop["replans"])
    assert re.search(r"re-plan 1 by UAV 1 around .*predicted GDOP gain 0\.\d+", proc.stderr)
    assert "final error" in proc.stdout and "CRLB sqrt(trace)" in proc.stdout
    # every node carried out the same re-plan, and its mock vehicle flew to the new slot
    plans = [
        json.loads((workdir / "state" / f"localise-6-uav{i}-plan.json").read_text())
        for i in range(1, 7)
    ]
    assert len({json.dumps(p["x"]) for p in plans}) == 1 and plans[0]["epoch"] >= 1
    centre = np.array(plans[0]["target_enu_m"])
    assert np.linalg.norm(centre[:2] - [1600.0, 1200.0]) < 100.0
    # the mock vehicles flew their missions: from their starts most of the way to the
    # re-planned slots by the end (the statuses' positions, read over MAVLink)
    flown = loop["final_positions_enu_m"]
    starts = {u["id"]: u["enu_m"] for u in plans[0]["uavs"]}
    from planner.scenario import load_scenario

    initial = load_scenario(scenario).initial_positions()
    for uid, slot in starts.items():
        left = np.linalg.norm(np.array(flown[str(uid)]) - slot)
        assert left < 0.2 * np.linalg.norm(initial[uid] - slot), (uid, left)
    assert (workdir / "logs" / "emitter.log").exists()
    for i in range(1, 7):
        log = (workdir / "logs" / f"node{i}.log").read_text()
        assert "re-plan mission of 3 items uploaded and verified" in log
