"""The swarm demo's verdict from what its processes left behind (no processes started)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from nodeharness import SCENARIOS

from planner.apps.swarm import SwarmOptions
from planner.apps.swarm_result import persona, summarise
from planner.scenario import load_scenario

SCENARIO = load_scenario(SCENARIOS / "paper-exp1.toml")
IDS = SCENARIO.uav_ids
PLAN = {"objective": "paper", "gdop_m": 2568.9, "gdop_bound_m": 217.1, "x": [1000.0, 0.25]}


def _status(i: int, **changes) -> dict:
    status = {
        "phase": "verified",
        "committed": True,
        "verified": True,
        "joined_mono_s": 10.0 + i,
        "committed_mono_s": 20.0 + 2 * i,
        "round": 20,
        "messages_sent": 40,
        "bytes_sent": 8000,
        "received": {"messages": 100, "bytes": 30000, "filtered": 20},
        "commit_round": 18 + i,
    }
    status.update(changes)
    return status


def _store(state: Path, plans: dict[int, dict]) -> None:
    state.mkdir(parents=True, exist_ok=True)
    for uid, plan in plans.items():
        (state / f"{SCENARIO.name}-uav{uid}-plan.json").write_text(json.dumps(plan))


def _summarise(tmp_path: Path, statuses, *, kill=(), finished=True, exit_codes=None, plans=None):
    state = tmp_path / "state"
    _store(state, {uid: PLAN for uid in IDS} if plans is None else plans)
    codes = {uid: 0 for uid in IDS} if exit_codes is None else exit_codes
    urls = {uid: f"udpout:127.0.0.1:{14550 + uid}" for uid in IDS}
    options = SwarmOptions(kill=kill, timeout_s=60.0)
    return summarise(SCENARIO, options, statuses, codes, finished, tmp_path, state, urls, 5.0)


def test_every_mission_verified_gives_the_plan_timings_and_traffic(tmp_path):
    statuses = {uid: _status(i) for i, uid in enumerate(IDS)}
    res = _summarise(tmp_path, statuses)
    assert res.ok and res.message == "every mission verified"
    assert res.plan == PLAN
    last = len(IDS) - 1
    # all joined at the last join, all committed at the last commit
    assert res.timings["joined_to_committed_s"] == pytest.approx((20.0 + 2 * last) - (10.0 + last))
    assert res.timings["commit_rounds"] == 18 + last
    assert res.traffic["messages_per_node_per_round"] == pytest.approx(2.0)
    assert res.traffic["decoded_messages_per_node_per_round"] == pytest.approx(4.0)
    assert [v["autopilot"] for v in res.vehicles] == [persona("mixed", uid) for uid in IDS]
    doc = res.to_json()
    assert doc["x"] == PLAN["x"] and doc["ok"] and doc["workdir"] == str(tmp_path)


def test_each_failure_is_named(tmp_path):
    a, b, c = IDS[0], IDS[1], IDS[2]
    statuses = {uid: _status(i) for i, uid in enumerate(IDS)}
    statuses[b] = _status(1, phase="failed", verified=False, error="upload refused")
    plans = {uid: PLAN for uid in IDS if uid != c}
    plans[a] = {**PLAN, "x": [900.0, 0.0]}
    codes = {uid: 0 for uid in IDS}
    codes[IDS[3]] = 2
    res = _summarise(tmp_path, statuses, finished=False, exit_codes=codes, plans=plans)
    assert not res.ok
    assert res.message == (
        f"timed out after 60.0 s; nodes committed 2 different plans; "
        f"no stored plan from UAVs [{c}]; missions not verified on UAVs [{b}]; "
        f"nodes [{IDS[3]}] exited with an error"
    )
    assert res.vehicles[1]["error"] == "upload refused"


def test_a_killed_node_neither_fails_the_demo_nor_counts_in_timings(tmp_path):
    dead = IDS[-1]
    statuses = {uid: _status(i) for i, uid in enumerate(IDS)}
    statuses[dead] = _status(0, verified=None, committed_mono_s=None, joined_mono_s=99.0)
    plans = {uid: PLAN for uid in IDS if uid != dead}
    res = _summarise(tmp_path, statuses, kill=((dead, 0.5),), exit_codes=None, plans=plans)
    assert res.ok, res.message
    assert [v["id"] for v in res.vehicles if v["killed"]] == [dead]
    survivors = len(IDS) - 2
    expected = (20.0 + 2 * survivors) - (10.0 + survivors)
    assert res.timings["joined_to_committed_s"] == pytest.approx(expected)


def test_no_status_at_all_is_a_failure_without_timings(tmp_path):
    res = _summarise(tmp_path, {}, plans={})
    assert not res.ok
    assert res.plan is None
    assert res.timings["joined_to_committed_s"] is None
    assert res.traffic["messages_per_node_per_round"] is None
    assert res.timings["commit_rounds"] == -1


def test_every_demo_run_gets_a_fresh_mission_key_unless_insecure(tmp_path):
    from planner.apps.swarm_launch import launch as _launch

    path = SCENARIOS / "paper-exp1.toml"
    runs = [_launch(path, SwarmOptions(workdir=tmp_path / f"r{k}")) for k in range(2)]
    keys = [r.key for r in runs]
    assert all(k is not None and len(k) == 32 for k in keys) and keys[0] != keys[1]
    for r in runs:
        assert r.key_file is not None and bytes.fromhex(r.key_file.read_text()) == r.key
        assert r.key_file.stat().st_mode & 0o077 == 0
    bare = _launch(path, SwarmOptions(workdir=tmp_path / "bare", insecure=True))
    assert bare.key is None and bare.key_file is None


def test_every_demo_run_gives_each_uav_an_identity_of_its_own(tmp_path):
    from links.mesh.identity import public_bytes, read_identity, read_roster
    from planner.apps.swarm_launch import _node_command
    from planner.apps.swarm_launch import launch as _launch

    run = _launch(SCENARIOS / "paper-exp1.toml", SwarmOptions(workdir=tmp_path))
    keys = tmp_path / "keys"
    roster = read_roster(keys / "roster.json")
    assert roster == run.roster and sorted(roster) == list(IDS)
    seeds = {uid: read_identity(keys / f"uav{uid}.identity") for uid in IDS}
    assert len(set(seeds.values())) == len(IDS)
    assert all(public_bytes(seeds[u]) == roster[u] for u in IDS)
    assert all((keys / f"uav{u}.identity").stat().st_mode & 0o077 == 0 for u in IDS)
    ports = {u: 7000 + u for u in IDS}
    cmd = _node_command(run, 2, "udpout:127.0.0.1:1", ports)
    assert cmd[cmd.index("--identity") + 1] == str(keys / "uav2.identity")


def test_swarm_options_reach_every_nodes_command_line(tmp_path):
    """``swarm --position vehicle`` (and the other planning flags) are handed to each
    ``parallax node``; what a node does with them is tested in process
    (``test_node.test_nodes_plan_from_their_vehicles_own_positions``)."""
    from planner.apps.swarm_launch import _node_command
    from planner.apps.swarm_launch import launch as _launch

    options = SwarmOptions(
        workdir=tmp_path, position_source="vehicle", objective="crlb", link_loss=0.2, seed=7
    )
    run = _launch(SCENARIOS / "paper-exp1.toml", options)
    ports = {u: 7000 + u for u in IDS}
    for uid in IDS:
        cmd = _node_command(run, uid, f"udpout:127.0.0.1:{9000 + uid}", ports)
        flags = dict(zip(cmd[1::2], cmd[2::2], strict=False))
        assert cmd[0] == "node" and flags["--id"] == str(uid)
        assert flags["--position"] == "vehicle" and flags["--objective"] == "crlb"
        assert flags["--link-loss"] == "0.2" and flags["--seed"] == "7"
        assert flags["--vehicle"] == f"udpout:127.0.0.1:{9000 + uid}"
