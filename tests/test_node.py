"""The onboard node as real processes on a real Zenoh mesh (no vehicles: simulation mode).

Each test starts one ``parallax node`` process per UAV on loopback and watches their
status messages from this process, as a ground station would.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import time

import numpy as np
import pytest
from nodeharness import SCENARIOS, NodeFormation, wait_for
from sockcheck import multicast_groups, violations

from links.mesh.wire import WIRE_VERSION, canonical
from planner.runtime.simulate import run_scenario

pytestmark = pytest.mark.slow

DONE = ("committed", "stopped")


def _assert_same_plan(form: NodeFormation, ids, expected_x):
    plans = {uid: form.plan(uid) for uid in ids}
    xs = {json.dumps(p["x"]) for p in plans.values()}
    assert len(xs) == 1, "nodes committed different plans"
    x = np.array(next(iter(plans.values()))["x"])
    np.testing.assert_allclose(x, expected_x, rtol=1e-9, atol=0)
    return plans


def test_zenoh_plan_equals_in_process_plan_under_asymmetric_loss(tmp_path):
    """Nine processes, crlb objective, 30 % independent drops per round and direction."""
    path = SCENARIOS / "paper-exp2.toml"
    args = ["--objective", "crlb", "--link-loss", "0.3", "--seed", "7"]
    with NodeFormation(path, tmp_path, extra=args) as form:
        ok = form.wait(lambda o: form.all_phase(DONE), 240.0)
        assert ok, form.logs()
        expected = run_scenario(
            form.scenario, objective="crlb", link_loss=0.3, seed=7, record=False
        )
        assert expected.result.x is not None
        plans = _assert_same_plan(form, form.scenario.uav_ids, expected.result.x)
        st = form.observer.statuses
        # the link model really dropped messages, and no round timed out before the
        # commit (else the graphs would differ from the simulation's)
        assert all(st[i]["rejected"]["dropped_by_link_model"] > 0 for i in st)
        assert all(st[i]["timeouts_to_commit"] == 0 for i in st)
        assert all(plans[i]["objective"] == "crlb" for i in plans)
    assert all(code == 0 for code in form.exit_codes.values()), form.exit_codes


def _adversary_shots(form: NodeFormation, captured: dict) -> list[tuple[str, str, bytes]]:
    """Bad messages for every member's keys: each node hears some of them."""
    keys = form.bus.keys
    shots = []
    for uid in form.scenario.uav_ids:
        state = keys.key("state", uid)
        status = keys.key("status", uid)
        base = {
            "v": WIRE_VERSION,
            "mission": form.scenario.name,
            "sender": uid,
            "kind": "status",
            "round": 0,
            "seq": time.time_ns() // 1000,
            "body": {"phase": "planning"},
        }
        shots += [
            ("garbage", status, b"\xff\xfe not json at all"),
            ("garbage", state, b'{"v": 1, "hello": 2}'),
            ("wrong_version", status, canonical({**base, "v": WIRE_VERSION + 1})),
            ("wrong_mission", status, canonical({**base, "mission": "another-mission"})),
            (
                "bad_value",
                status,
                canonical({**base, "body": {"phase": 0.5}}).replace(b"0.5", b"NaN"),
            ),
            ("forged", status, canonical(base) + b""),  # no tag while a key is set
            ("forged", status, json.dumps({**base, "tag": "ab" * 32}).encode()),
        ]
    for uid, raw in captured.items():  # a real, signed message heard earlier, sent again
        shots.append(("replayed", keys.key("status", uid), raw))
    return shots


def test_garbage_forged_and_replayed_messages_are_counted_and_the_plan_is_right(tmp_path):
    path = SCENARIOS / "paper-exp1.toml"
    key_hex = secrets.token_hex(32)
    with NodeFormation(path, tmp_path, key_hex=key_hex, extra=["--seed", "3"]) as form:
        # capture one genuine status message per node (raw bytes) to replay later
        captured: dict[int, bytes] = {}
        raw_sub = form.bus._session.declare_subscriber(  # a tap beside the observer
            form.bus.keys.prefix + "/status/*",
            lambda s: captured.setdefault(
                int(str(s.key_expr).rsplit("/", 1)[1]), s.payload.to_bytes()
            ),
        )
        try:
            assert wait_for(lambda: len(captured) == 6, 120.0), form.logs()
        finally:
            raw_sub.undeclare()
        time.sleep(0.5)  # the originals have been accepted: the copies are replays
        shots = _adversary_shots(form, captured)
        for _ in range(3):
            for _reason, key, payload in shots:
                form.bus.put_raw(key, payload)
            time.sleep(0.05)
        ok = form.wait(lambda o: form.all_phase(DONE), 120.0)
        assert ok, form.logs()
        time.sleep(1.0)  # statuses after the last shots
        form.observer.poll(0.5)
        st = form.observer.statuses
        for uid, s in st.items():
            rej = s["rejected"]
            for reason in (
                "garbage",
                "wrong_version",
                "wrong_mission",
                "bad_value",
                "forged",
                "replayed",
            ):
                assert rej[reason] > 0, (uid, reason, rej)
        # every node kept running and reports status; the plan is the in-process one
        assert all(p.popen.poll() is None for p in form.procs.values())
        expected = run_scenario(form.scenario, seed=3, record=False).result.x
        _assert_same_plan(form, form.scenario.uav_ids, expected)
    assert all(code == 0 for code in form.exit_codes.values()), form.exit_codes


def test_a_killed_node_is_replanned_around(tmp_path):
    path = SCENARIOS / "paper-exp2.toml"
    victim = 4
    # rounds paced at 50 ms (pacing never changes the plan): the run lasts seconds, so the
    # kill lands mid-run however fast the machine is
    extra = [
        "--objective",
        "crlb",
        "--link-loss",
        "0.2",
        "--peer-timeout",
        "1.5",
        "--round-period",
        "0.05",
    ]
    with NodeFormation(path, tmp_path, extra=extra) as form:
        started = form.wait(
            lambda o: all(
                o.statuses.get(i, {}).get("round", -1) >= 3 and not o.statuses[i].get("committed")
                for i in form.scenario.uav_ids
            ),
            120.0,
        )
        assert started, form.logs()
        os.kill(form.procs[victim].pid, signal.SIGKILL)
        form.exit_codes[victim] = form.procs[victim].stop(5.0)
        survivors = [i for i in form.scenario.uav_ids if i != victim]
        ok = form.wait(lambda o: form.all_phase(DONE, survivors), 180.0)
        assert ok, form.logs()
        plans = {uid: form.plan(uid) for uid in survivors}
        assert len({json.dumps(p["x"]) for p in plans.values()}) == 1
        plan = plans[survivors[0]]
        assert [u["id"] for u in plan["uavs"]] == sorted(survivors)
        assert plan["members"] == sorted(survivors) and plan["epoch"] == 1
        pos = np.array([u["enu_m"] for u in plan["uavs"]])
        d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(pos)) * 1e9
        assert d.min() >= form.scenario.min_separation_m
    assert form.exit_codes[victim] == -signal.SIGKILL
    assert all(form.exit_codes[i] == 0 for i in survivors), form.exit_codes


def test_nodes_open_only_loopback_tcp_and_no_multicast(tmp_path):
    before = multicast_groups()
    with NodeFormation(SCENARIOS / "paper-exp1.toml", tmp_path) as form:
        assert form.wait(lambda o: form.all_phase(DONE), 120.0), form.logs()
        for p in form.procs.values():
            assert violations(p.pid) == [], p.name
        assert violations(os.getpid()) == []  # the ground station too
        assert multicast_groups() == before
