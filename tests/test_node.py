"""The onboard node's logic, in process: real nodes on the memory mesh, a virtual clock.

Each test runs one :class:`~planner.runtime.node.Node` per UAV in this process
(:mod:`inprocess`): the same code as ``parallax node``, the same wire bytes, validation
and link model as over Zenoh, but no sockets, and timeouts that cost no wall time. A run
is deterministic, so the plans are compared bit for bit with the in-process simulation
(``parallax plan``). Real processes over Zenoh: ``test_node_processes.py``.
"""

from __future__ import annotations

import asyncio
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from inprocess import Formation, epoch_plan, epoch_run, mock_at_home
from pymavlink import mavutil

from links.mavlink.items import deg_to_e7
from links.mesh.body import encode_body
from links.mesh.bus import MeshConfig
from links.mesh.keys import MissionKeys
from links.mesh.wire import MAX_MESSAGE_BYTES, WIRE_VERSION, frame
from planner.assemble import build_epoch, build_schedule
from planner.core import dsspa
from planner.core.message import StateMessage
from planner.runtime.node import EXIT_FAILED, EXIT_OK
from planner.runtime.simulate import run_scenario
from planner.scenario import Scenario, load_scenario, parse_scenario

MAV = mavutil.mavlink
SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
KEY = bytes.fromhex("5a" * 32)


def _x(plan: dict) -> list[float]:
    return plan["x"]


def _as_floats(x: np.ndarray) -> list[float]:
    return [float(v) for v in x]


@pytest.mark.parametrize(
    ("name", "flags"),
    [
        ("paper-exp2", {"objective": "crlb", "link_loss": 0.3, "seed": 7}),
        ("altitude-exp1", {"link_loss": 0.2, "seed": 2}),
    ],
)
def test_under_link_loss_every_node_commits_the_simulations_plan_bit_for_bit(tmp_path, name, flags):
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    form = Formation(scenario, tmp_path, **flags)
    form.run(until=lambda f: f.all_phase("committed"))
    expected = run_scenario(scenario, record=False, **flags).result
    assert expected.x is not None
    for uid in form.ids:
        plan, st = form.plan(uid), form.status(uid)
        assert _x(plan) == _as_floats(expected.x), uid
        # the same messages in every round: each node commits in the simulation's round
        assert st.commit_round == expected.states[uid].agreement.commit_round, uid
        assert plan["members"] == list(form.ids) and plan["epoch"] == 0
        # the link model really dropped messages, and no round timed out before the
        # commit (else the round graphs would not be the simulation's)
        assert st.rejected["dropped_by_link_model"] > 0
        assert st.timeouts_to_commit == 0
        assert st.committed and st.plan_digest == plan["plan_digest"]
    assert form.exit_codes == dict.fromkeys(form.ids, EXIT_OK)
    assert all(form.status(i).phase == "stopped" for i in form.ids)  # the last word


def test_a_killed_node_is_replanned_around_and_the_survivors_plan_is_the_simulations(
    tmp_path,
):
    scenario = load_scenario(SCENARIOS / "paper-exp2.toml")
    victim, flags = 4, {"objective": "crlb", "link_loss": 0.2}
    survivors = sorted(i for i in scenario.uav_ids if i != victim)

    async def kill_mid_run(f: Formation) -> None:
        await f.until(lambda f: f.status(victim).round >= 3)
        assert not f.status(victim).committed
        f.kill(victim)

    form = Formation(
        scenario, tmp_path, peer_timeout_s=1.5, round_timeout_s=2.0, round_period_s=0.05, **flags
    )
    form.run(until=lambda f: f.all_phase("committed", ids=survivors), script=kill_mid_run)
    expected = epoch_run(scenario, survivors, 1, **flags)
    for uid in survivors:
        plan = form.plan(uid)
        assert expected.x is not None and _x(plan) == _as_floats(expected.x), uid
        assert form.status(uid).commit_round == expected.states[uid].agreement.commit_round
        assert plan["members"] == survivors and plan["epoch"] == 1
        assert [u["id"] for u in plan["uavs"]] == survivors
    pos = np.array([u["enu_m"] for u in form.plan(survivors[0])["uavs"]])
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(pos)) * 1e9
    assert d.min() >= scenario.min_separation_m
    # some neighbour of the victim waited for it (a round timed out) and called it lost;
    # the others followed that neighbour's smaller epoch
    near = build_schedule(scenario).neighbours(victim)
    assert any(form.status(j).timeouts >= 1 for j in near)
    assert form.exit_codes[victim] is None
    assert all(form.exit_codes[i] == EXIT_OK for i in survivors)


def test_a_lost_cut_vertex_is_replanned_around_over_the_repaired_graph(tmp_path):
    """UAV 2 is UAV 3's only link: without it the survivors' graph gains the link 1-3,
    and the link model of the new epoch must let it through."""
    text = (SCENARIOS / "paper-exp1.toml").read_text(encoding="utf-8")
    old = "edges = [[1, 2], [1, 4], [1, 6], [2, 3], [3, 4], [4, 5], [5, 6]]"
    assert old in text
    chain = "edges = [[1, 2], [1, 4], [1, 6], [2, 3], [4, 5], [5, 6]]"
    scenario = parse_scenario(text.replace(old, chain), name="cut-vertex")
    victim, survivors = 2, [1, 3, 4, 5, 6]
    assert (1, 3) in build_epoch(scenario, survivors, 1).schedule.edges  # the repair

    async def kill_mid_run(f: Formation) -> None:
        await f.until(lambda f: f.status(victim).round >= 3)
        f.kill(victim)

    form = Formation(scenario, tmp_path, peer_timeout_s=1.5, round_period_s=0.05)
    form.run(until=lambda f: f.all_phase("committed", ids=survivors), script=kill_mid_run)
    expected = epoch_plan(scenario, survivors, 1)
    for uid in survivors:
        assert _x(form.plan(uid)) == expected, uid


# -- hostile traffic ---------------------------------------------------------------------

ENVELOPE_REASONS = (
    "oversized",
    "garbage",
    "wrong_version",
    "wrong_mission",
    "non_member",
    "forged",
)


def _bad_envelopes(scenario: Scenario, uid: int) -> list[tuple[str, str, bytes]]:
    """Messages on ``uid``'s keys that the mesh must refuse, with the reason expected."""
    keys = MissionKeys(scenario.name)
    state, status = keys.key("state", uid), keys.key("status", uid)
    other = b"a key that is not the mission's"
    base = {"mission": scenario.name, "sender": uid, "kind": "status", "round": 0, "seq": 1}
    body = encode_body({"phase": "planning"})

    def forged(key: bytes | None = other, **over: object) -> bytes:
        return frame(**{**base, **over}, body=body, key=key)  # type: ignore[arg-type]

    return [
        ("oversized", status, b"PX" + bytes(MAX_MESSAGE_BYTES)),
        ("garbage", status, b"\xff\xfe not a message at all"),
        ("garbage", state, b'{"v": 1, "hello": 2}'),
        ("wrong_version", status, forged(version=WIRE_VERSION + 1)),
        ("wrong_mission", status, forged(mission="another-mission")),
        ("non_member", status, forged(sender=999)),
        ("forged", status, forged(None)),  # no tag while a key is set
        ("forged", status, forged()),  # a tag under another key
    ]


def _member_bodies(scenario: Scenario, uid: int) -> tuple[list[dict], dict]:
    """Malformed state bodies and a well-formed one of a foreign epoch, from ``uid``."""
    epoch = build_epoch(scenario)
    _, msg = dsspa.step(
        dsspa.init_state(epoch.problem, uid, config=epoch.config),
        [],
        0,
        problem=epoch.problem,
        config=epoch.config,
    )
    good = StateMessage(msg, epoch.members).to_body()
    malformed = [
        {**good, "shares": "not an object"},
        {**good, "epoch": [[0, (1 << 32) - 1]]},  # four billion members from a few bytes
        StateMessage(msg, (*epoch.members, max(epoch.members) + 1)).to_body(),  # > formation
    ]
    stale = StateMessage(msg, (*epoch.members[:-1], max(epoch.members) + 1)).to_body()
    return malformed, stale


def test_garbage_forged_replayed_and_foreign_messages_are_counted_and_ignored(tmp_path):
    """Six nodes with a mission key; three volleys of bad traffic on every member's keys:
    each node counts exactly what reached it from its neighbours' keys, keeps planning
    and commits the simulation's plan."""
    scenario = load_scenario(SCENARIOS / "paper-exp1.toml")
    volleys, captured = 3, {}

    async def attack(f: Formation) -> None:
        assert f.network is not None
        tap = f.network.attach(
            MeshConfig(scenario.name, 4242, frozenset(scenario.uav_ids), key=KEY, observer=True)
        )
        try:
            await f.until(lambda f: all(f.status(i).round >= 2 for i in f.ids))
            while len({(e.sender, e.kind) for e in captured.values()}) < 2 * len(f.ids):
                for env in tap.receive(0):
                    captured.setdefault((env.sender, env.kind), env)
                await asyncio.sleep(0.01)
            for _ in range(volleys):
                for uid in f.ids:
                    for _reason, key, payload in _bad_envelopes(scenario, uid):
                        f.network.inject(key, payload)
                    malformed, stale = _member_bodies(scenario, uid)
                    bus = f.nodes[uid].bus
                    assert bus is not None
                    for body in (*malformed, stale):
                        bus.publish("state", f.status(uid).round, body)
                for (uid, kind), env in captured.items():  # genuine and signed, sent again
                    f.network.inject(MissionKeys(scenario.name).key(kind, uid), env.raw)
                await asyncio.sleep(0.05)
            assert not any(f.status(i).committed for i in f.ids)  # all of it mid-run
        finally:
            tap.close()

    form = Formation(scenario, tmp_path, key=KEY, seed=3, round_period_s=0.1)
    form.run(until=lambda f: f.all_phase("committed"), script=attack)
    neighbours = build_schedule(scenario).neighbours
    for uid in form.ids:
        rej, heard = form.status(uid).rejected, len(neighbours(uid))
        per_key = {r: sum(s[0] == r for s in _bad_envelopes(scenario, 1)) for r in ENVELOPE_REASONS}
        for reason in ENVELOPE_REASONS:  # only the neighbours' keys are listened to
            assert rej[reason] == volleys * heard * per_key[reason], (uid, reason, rej)
        assert rej["replayed"] == volleys * heard * 2, (uid, rej)  # a state and a status
        assert rej["malformed_body"] == volleys * heard * 3, (uid, rej)
        assert rej["stale_epoch"] == volleys * heard, (uid, rej)
    expected = run_scenario(scenario, seed=3, record=False).result
    assert expected.x is not None
    for uid in form.ids:  # the same messages were absorbed as in the simulation
        assert _x(form.plan(uid)) == _as_floats(expected.x), uid
        assert form.status(uid).commit_round == expected.states[uid].agreement.commit_round
    assert form.exit_codes == dict.fromkeys(form.ids, EXIT_OK)


# -- membership ----------------------------------------------------------------------------


def test_a_smaller_member_list_while_its_member_is_still_heard_is_held_not_followed(tmp_path):
    """Every other member announces an epoch without UAV 6 (as a compromised member or a
    confused one could): UAV 6 still beats, nobody has found it silent and no majority
    plans without it, so nobody follows; everyone commits the clean plan of all six."""
    scenario = load_scenario(SCENARIOS / "paper-exp1.toml")
    left_out = 6
    members = sorted(i for i in scenario.uav_ids if i != left_out)
    epoch = build_epoch(scenario, members, 1)

    async def announce(f: Formation) -> None:
        await f.until(lambda f: all(f.status(i).round >= 3 for i in f.ids))
        for uid in members:  # each one's true first message of the smaller epoch
            state = dsspa.init_state(epoch.problem, uid, config=epoch.config)
            _, msg = dsspa.step(state, [], 0, problem=epoch.problem, config=epoch.config)
            bus = f.nodes[uid].bus
            assert bus is not None
            bus.publish("state", 0, StateMessage(msg, epoch.members).to_body())

    form = Formation(scenario, tmp_path, key=KEY, round_period_s=0.02)
    form.run(until=lambda f: f.all_phase("committed"), script=announce)
    expected = run_scenario(scenario, record=False).result
    assert expected.x is not None
    neighbours = build_schedule(scenario).neighbours
    for uid in form.ids:
        plan = form.plan(uid)
        assert _x(plan) == _as_floats(expected.x), uid
        assert plan["members"] == list(form.ids) and plan["epoch"] == 0
        heard = len([j for j in neighbours(uid) if j != left_out])
        assert form.status(uid).rejected["unconfirmed_epoch"] == heard, uid
    assert form.exit_codes == dict.fromkeys(form.ids, EXIT_OK)


def test_a_member_nobody_hears_is_planned_without_and_told_so_by_the_majority(tmp_path):
    """UAV 6's sending side fails (it still hears the others): they find it silent and
    re-plan without it; UAV 6 sees a majority plan without it and stops with one line."""
    scenario = load_scenario(SCENARIOS / "paper-exp1.toml")
    left_out = 6
    members = sorted(i for i in scenario.uav_ids if i != left_out)

    async def cut(f: Formation) -> None:
        await f.until(lambda f: all(f.status(i).round >= 3 for i in f.ids))
        assert f.network is not None
        for j in members:
            f.network.set_loss(left_out, j, 1.0)

    form = Formation(scenario, tmp_path, key=KEY, round_period_s=0.05, peer_timeout_s=1.5)
    form.run(
        until=lambda f: f.all_phase("committed", ids=members) and f.all_phase("failed", ids=[6]),
        script=cut,
    )
    expected = epoch_run(scenario, members, 1)
    assert expected.x is not None
    for uid in members:
        plan = form.plan(uid)
        assert _x(plan) == _as_floats(expected.x), uid
        assert plan["members"] == members and plan["epoch"] == 1
    st = form.status(left_out)
    assert st.error == f"UAV {left_out} was left out of the formation by its peers"
    assert not (form.state_dir / f"{scenario.name}-uav{left_out}-plan.json").exists()
    assert form.exit_codes[left_out] == EXIT_FAILED
    assert all(form.exit_codes[i] == EXIT_OK for i in members)


def test_a_node_runs_the_member_list_it_is_given_and_fails_if_a_member_never_joins(tmp_path):
    scenario = load_scenario(SCENARIOS / "paper-exp1.toml")
    form = Formation(scenario, tmp_path, ids=[1, 2, 3, 4, 5], join_timeout_s=2.0)
    form.run(until=lambda f: len(f.exit_codes) == 5)
    for uid in form.ids:
        st = form.status(uid)
        assert st.phase == "failed" and st.error == "members [6] did not join within 2.0 s"
        assert form.exit_codes[uid] == EXIT_FAILED
    assert 2.0 <= form.now < 3.0  # virtual seconds: the join timeout, not more


# -- stopping and pacing --------------------------------------------------------------------


def test_a_stop_while_planning_ends_every_node_without_a_plan(tmp_path):
    scenario = load_scenario(SCENARIOS / "altitude-exp1.toml")

    async def stop_mid_run(f: Formation) -> None:
        await f.until(lambda f: all(f.status(i).round >= 5 for i in f.ids))
        for node in f.nodes.values():
            node.request_stop()  # what the SIGINT/SIGTERM handler does

    form = Formation(scenario, tmp_path, round_period_s=0.05)
    form.run(until=lambda f: len(f.exit_codes) == len(f.ids), script=stop_mid_run)
    for uid in form.ids:
        st = form.status(uid)
        assert st.phase == "stopped" and st.error is None and not st.committed
        assert form.exit_codes[uid] == EXIT_FAILED  # stopped before it had a plan
    assert not form.state_dir.exists() or not any(form.state_dir.iterdir())


def test_a_stop_right_after_a_replan_stores_and_uploads_nothing(tmp_path):
    """SIGTERM (request_stop) as the survivors start the epoch without a killed member:
    no node stores a plan of either epoch, none uploads, all stop cleanly."""
    scenario = load_scenario(SCENARIOS / "altitude-exp1.toml")
    vehicles = {uid: mock_at_home(uid, scenario) for uid in scenario.uav_ids}
    victim = 3
    survivors = [i for i in scenario.uav_ids if i != victim]

    async def kill_then_stop(f: Formation) -> None:
        await f.until(lambda f: all(f.status(i).round >= 3 for i in f.ids))
        f.kill(victim)
        await f.until(lambda f: any(f.status(i).epoch == 1 for i in survivors))
        for uid in survivors:
            f.nodes[uid].request_stop()

    form = Formation(scenario, tmp_path, vehicles=vehicles, round_period_s=0.05, peer_timeout_s=1.0)
    form.run(
        until=lambda f: all(f.exit_codes.get(i) is not None for i in survivors),
        script=kill_then_stop,
    )
    for uid in survivors:
        st = form.status(uid)
        assert st.phase == "stopped" and st.error is None and not st.committed, uid
        assert form.exit_codes[uid] == EXIT_FAILED
        assert form.vehicles[uid].autopilot.user_items == [], uid
    assert not form.state_dir.exists() or not any(form.state_dir.iterdir())


def test_round_pacing_sets_the_round_rate_and_never_changes_the_plan(tmp_path):
    scenario = load_scenario(SCENARIOS / "altitude-exp1.toml")
    period = 0.1
    runs = {}
    for paced in (0.0, period):
        form = Formation(scenario, tmp_path / str(paced), round_period_s=paced, link_loss=0.1)
        form.run(until=lambda f: f.all_phase("committed"))
        runs[paced] = form
    expected = run_scenario(scenario, link_loss=0.1, record=False).result.x
    # the nodes open their buses in worker threads, so which of them sees all the others
    # at its first look (and which one poll later) is up to the threads; once the last
    # has joined, unpaced rounds take no (virtual) time at all
    all_joined = max(runs[0.0].status(uid).joined_s for uid in scenario.uav_ids)
    for uid in scenario.uav_ids:
        fast, slow = runs[0.0].status(uid), runs[period].status(uid)
        assert _x(runs[0.0].plan(uid)) == _x(runs[period].plan(uid)) == _as_floats(expected)
        assert fast.committed_s == all_joined  # unpaced: no (virtual) time passes
        rounds = slow.round  # rounds this node stepped, each at least one period long
        slow_joined = max(runs[period].status(j).joined_s for j in scenario.uav_ids)
        assert slow.committed_s - slow.joined_s >= (slow.commit_round - 1) * period, uid
        assert slow.committed_s - slow_joined <= rounds * period + 1e-9, uid


def test_every_node_uploads_its_own_slot_to_its_vehicle_and_verifies_it(tmp_path):
    """In process, with in-memory vehicles (real MAVLink frames): each mock ends up holding
    the three-item mission of its own slot of the committed plan, in the relative frame
    for ArduPilot and AMSL for PX4 (``altitude_frame = "auto"``: PX4 resets home when it
    arms); one vehicle that loses 30 % of its requests is retried until it verifies too."""
    scenario = load_scenario(SCENARIOS / "altitude-exp1.toml")
    vehicles = {uid: mock_at_home(uid, scenario) for uid in scenario.uav_ids}
    lossy = scenario.uav_ids[2]
    vehicles[lossy] = mock_at_home(lossy, scenario, lose_requests=0.3, seed=4)
    form = Formation(scenario, tmp_path, vehicles=vehicles)
    form.run(until=lambda f: f.all_phase("verified", "failed"))
    assert all(form.status(i).verified for i in form.ids), {
        i: form.status(i).error for i in form.ids
    }
    for uid in form.ids:
        slot = next(u for u in form.plan(uid)["uavs"] if u["id"] == uid)
        items = form.vehicles[uid].autopilot.user_items
        assert [i.command for i in items] == [
            MAV.MAV_CMD_NAV_TAKEOFF,
            MAV.MAV_CMD_NAV_WAYPOINT,
            MAV.MAV_CMD_NAV_LOITER_UNLIM,
        ], uid
        hold = items[-1]
        assert hold.x == deg_to_e7(slot["lat_deg"]) and hold.y == deg_to_e7(slot["lon_deg"])
        if form.vehicles[uid].autopilot.persona.home_at_seq0:  # ArduPilot: relative, in cm
            assert hold.frame == MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT
            assert hold.z == pytest.approx(slot["alt_m"] - scenario.origin.alt_m, abs=0.01)
        else:
            assert hold.frame == MAV.MAV_FRAME_GLOBAL_INT
            assert hold.z == pytest.approx(slot["alt_m"], abs=1e-3)
        assert form.status(uid).verified is True
    assert form.vehicles[lossy].autopilot.stats["requests_lost"] > 0
    assert form.exit_codes == dict.fromkeys(form.ids, EXIT_OK)


def test_a_vehicle_that_refuses_the_mission_fails_its_node_alone(tmp_path):
    scenario = load_scenario(SCENARIOS / "altitude-exp1.toml")
    bad = scenario.uav_ids[0]
    vehicles = {uid: mock_at_home(uid, scenario) for uid in scenario.uav_ids}
    vehicles[bad] = mock_at_home(bad, scenario, nack=MAV.MAV_MISSION_NO_SPACE)
    form = Formation(scenario, tmp_path, vehicles=vehicles)
    form.run(until=lambda f: f.all_phase("verified", "failed"))
    st = form.status(bad)
    assert st.phase == "failed" and st.verified is False
    assert "mission upload failed" in (st.error or "") and "NO_SPACE" in (st.error or "")
    assert form.exit_codes[bad] == EXIT_FAILED
    assert all(form.status(i).verified for i in form.ids if i != bad)
    assert all(form.exit_codes[i] == EXIT_OK for i in form.ids if i != bad)
    assert form.vehicles[bad].autopilot.user_items == []


def test_nodes_plan_from_their_vehicles_own_positions(tmp_path, caplog):
    """``position_source = "vehicle"``: each node reads where its own vehicle is and asks
    the others for theirs (info queries over the mesh); all build the same problem, so
    they commit one plan, and it is not the plan of the scenario's positions."""
    scenario = load_scenario(SCENARIOS / "altitude-exp1.toml")
    shift = {uid: (40.0 * k, -25.0 * k, 0.0) for k, uid in enumerate(scenario.uav_ids)}
    vehicles = {
        uid: dataclasses.replace(mock_at_home(uid, scenario), start_enu_m=shift[uid])
        for uid in scenario.uav_ids
    }
    caplog.set_level("INFO", logger="parallax.node")
    form = Formation(scenario, tmp_path, vehicles=vehicles, position_source="vehicle")
    form.run(until=lambda f: f.all_phase("verified", "failed"))
    assert all(form.status(i).verified for i in form.ids)
    plans = {uid: _x(form.plan(uid)) for uid in form.ids}
    assert len({tuple(x) for x in plans.values()}) == 1
    x = next(iter(plans.values()))
    np.testing.assert_allclose(x[0::2], [1000.0], rtol=1e-9)
    from_scenario = run_scenario(scenario, record=False).result.x
    assert not np.allclose(x[1::2], from_scenario[1::2], atol=1e-3)  # they follow the vehicles
    said = [r for r in caplog.records if "planning from the vehicles' own positions" in r.message]
    assert len(said) == len(form.ids)
