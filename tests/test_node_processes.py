"""The onboard node as real processes on a real Zenoh mesh (no vehicles): integration.

Each test starts one ``parallax node`` process per UAV on loopback and watches their
status messages from this process, as a ground station would. The node's logic is
tested in process (``test_node.py``); these show that the real transport changes
nothing: the plan is ``parallax plan``'s, a killed process is re-planned around, every
socket is loopback, and SIGTERM ends each node with status 0.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from nodeharness import SCENARIOS, NodeFormation
from sockcheck import multicast_groups, violations

pytestmark = pytest.mark.slow

DONE = ("committed", "stopped")
PLAN_FIELDS = ("objective", "x", "gdop_m", "gdop_bound_m", "uavs", "target_enu_m", "origin")


def _parallax_plan(tmp_path, scenario_path, flags: list[str]) -> dict:
    out = tmp_path / "parallax-plan.json"
    cmd = [sys.executable, "-m", "planner.cli", "plan", str(scenario_path), "--quiet"]
    subprocess.run([*cmd, *flags, "--json", str(out)], check=True, timeout=300)
    return json.loads(out.read_text(encoding="utf-8"))


def test_six_processes_commit_parallax_plans_plan_over_loopback_only(tmp_path):
    """altitude-exp1, crlb, 30 % independent drops per round and direction."""
    path = SCENARIOS / "altitude-exp1.toml"
    flags = ["--objective", "crlb", "--link-loss", "0.3", "--seed", "2"]
    before = multicast_groups()
    with NodeFormation(path, tmp_path, extra=flags) as form:
        assert form.wait(lambda o: form.all_phase(DONE), 240.0), form.logs()
        for p in form.procs.values():  # still running, sessions open
            assert violations(p.pid) == [], p.name
        assert violations(os.getpid()) == []  # the ground station too
        assert multicast_groups() == before
        st = form.observer.statuses
        # the link model really dropped messages, and no round timed out before the
        # commit (else the graphs would differ from the simulation's)
        assert all(st[i]["rejected"]["dropped_by_link_model"] > 0 for i in st)
        assert all(st[i]["timeouts_to_commit"] == 0 for i in st)
        plans = {uid: form.plan(uid) for uid in form.scenario.uav_ids}
    expected = _parallax_plan(tmp_path, path, flags)
    for uid, plan in plans.items():
        for field in PLAN_FIELDS:
            assert plan[field] == expected[field], (uid, field)
    assert all(code == 0 for code in form.exit_codes.values()), form.exit_codes


def test_a_killed_process_is_replanned_around(tmp_path):
    path = SCENARIOS / "paper-exp1.toml"
    victim = 5
    # rounds paced at 500 ms (pacing never changes the plan): the nodes commit at round
    # 10-12, so the ground station has about 4 s to see every node past round 2 and not
    # committed, also on a loaded machine, and the kill lands mid-run
    extra = ["--link-loss", "0.2", "--peer-timeout", "1.5", "--round-period", "0.5"]
    with NodeFormation(path, tmp_path, extra=extra) as form:
        started = form.wait(
            lambda o: all(
                o.statuses.get(i, {}).get("round", -1) >= 2 and not o.statuses[i].get("committed")
                for i in form.scenario.uav_ids
            ),
            120.0,
        )
        assert started, form.logs()
        os.kill(form.procs[victim].pid, signal.SIGKILL)
        form.exit_codes[victim] = form.procs[victim].stop(5.0)
        survivors = sorted(i for i in form.scenario.uav_ids if i != victim)
        ok = form.wait(lambda o: form.all_phase(DONE, survivors), 180.0)
        assert ok, form.logs()
        plans = {uid: form.plan(uid) for uid in survivors}
    assert len({json.dumps(p["x"]) for p in plans.values()}) == 1
    plan = plans[survivors[0]]
    assert [u["id"] for u in plan["uavs"]] == survivors
    assert plan["members"] == survivors and plan["epoch"] == 1
    pos = np.array([u["enu_m"] for u in plan["uavs"]])
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(pos)) * 1e9
    assert d.min() >= form.scenario.min_separation_m
    assert form.exit_codes[victim] == -signal.SIGKILL
    assert all(form.exit_codes[i] == 0 for i in survivors), form.exit_codes


def test_processes_started_again_rejoin_mid_plan_and_resume_after_the_commit(tmp_path):
    """Two restarts by SIGTERM and the same command line: UAV 4 while the formation plans
    (it says it rejoins, the others take it back into a new epoch and all commit one plan
    with it), then UAV 2 after the commit (it resumes its stored plan: no epoch joined,
    exit 0)."""
    path = SCENARIOS / "paper-exp1.toml"
    # a peer timeout well above a loaded machine's scheduling stalls: the test is about
    # the rejoin, not about members found silent while 9 processes share 2 cores
    extra = ["--peer-timeout", "4.0", "--round-period", "0.5"]
    with NodeFormation(path, tmp_path, extra=extra) as form:
        ids = form.scenario.uav_ids
        mid = form.wait(
            lambda o: all(
                o.statuses.get(i, {}).get("round", -1) >= 6 and not o.statuses[i].get("committed")
                for i in ids
            ),
            120.0,
        )
        assert mid, form.logs()
        assert form.restart(4) == 1  # stopped before it had a plan
        assert form.wait(lambda o: form.all_phase(DONE, ids), 180.0), form.logs()
        digest = form.plan(2)["plan_digest"]
        assert form.restart(2) == 0
        again = form.wait(
            lambda o: (
                o.statuses.get(2, {}).get("phase") == "committed"
                and o.statuses[2].get("join_s") is None
            ),
            60.0,
        )
        assert again, form.logs()
        assert form.observer.statuses[2]["plan_digest"] == digest
    log4 = (tmp_path / "logs" / "node4-restarted.log").read_text(encoding="utf-8")
    assert "rejoining" in log4 and "taken back into epoch" in log4 and "Traceback" not in log4
    plans = [form.plan(i) for i in sorted(ids)]
    assert all(p["members"] == sorted(ids) for p in plans)
    assert len({p["plan_digest"] for p in plans}) == 1 and plans[0]["epoch"] >= 1
    assert all(form.exit_codes[i] == 0 for i in ids), form.exit_codes
