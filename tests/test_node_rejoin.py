"""A node started again, in process (memory mesh, virtual time): after the commit it
resumes its stored plan without re-planning anybody; killed during its upload it uploads
again and verifies; killed while the formation plans it rejoins: the others take it
back into a new epoch and the whole formation commits the plan of a fresh start (or, not
taken back, it says so in one line and exits 3 while the others plan around it); with
its state lost after the commit it adopts the plan the others committed."""

from __future__ import annotations

import json
from pathlib import Path

from inprocess import Formation, epoch_plan, mock_at_home

from planner.runtime.node import EXIT_OK, membership
from planner.runtime.node.restart import REJOIN_BUILD_S
from planner.runtime.node.service import EXIT_CANNOT_REJOIN
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
SCENARIO = load_scenario(SCENARIOS / "altitude-exp1.toml")
IDS = tuple(sorted(SCENARIO.uav_ids))
KEY = bytes.fromhex("3c" * 32)
AGAIN = IDS[2]


def test_restarted_after_the_commit_it_resumes_and_nobody_replans(tmp_path):
    digests: dict[int, str | None] = {}
    started: list[object] = []

    async def restart(f: Formation) -> None:
        await f.until(lambda f: f.all_phase("committed"))
        digests.update({i: f.status(i).plan_digest for i in IDS})
        f.kill(AGAIN)
        f.start_again(AGAIN)
        started.append(f.nodes[AGAIN])

    form = Formation(SCENARIO, tmp_path, key=KEY)
    form.run(
        until=lambda f: bool(started) and f.status(AGAIN).phase == "committed",
        script=restart,
    )
    st = form.status(AGAIN)
    assert st.committed and st.plan_digest == digests[AGAIN] and st.error is None
    assert st.joined_s is None and st.round == -1  # it joined no epoch, ran no round
    assert all(form.status(i).epoch == 0 and form.status(i).committed for i in IDS)
    assert form.exit_codes == dict.fromkeys(IDS, EXIT_OK)


def test_killed_during_its_upload_it_uploads_again_and_verifies(tmp_path):
    vehicles = {uid: mock_at_home(uid, SCENARIO) for uid in IDS}
    first = Formation(SCENARIO, tmp_path, vehicles=vehicles, key=KEY)
    first.run(until=lambda f: f.all_phase("verified", "failed"))
    assert first.exit_codes == dict.fromkeys(IDS, EXIT_OK)
    # what a kill during the upload leaves: the plan stored, the upload not recorded as
    # verified, the vehicle holding part of the mission
    session = first.state_dir / f"{SCENARIO.name}-uav{AGAIN}-session.json"
    doc = json.loads(session.read_text())
    assert doc["uploaded"] is True and doc["plan_digest"] == first.status(AGAIN).plan_digest
    session.write_text(json.dumps({**doc, "uploaded": False}))
    mock = first.mocks[AGAIN]
    full = list(mock.mission)
    mock.mission = full[:1]
    again = Formation(SCENARIO, tmp_path, ids=[AGAIN], vehicles_of=first, key=KEY)
    again.run(until=lambda f: f.all_phase("verified", "failed"))
    st = again.status(AGAIN)
    assert st.verified is True and st.error is None and st.joined_s is None
    assert st.plan_digest == first.status(AGAIN).plan_digest
    assert mock.mission_server.uploads_completed == 2 and mock.mission == full
    assert json.loads(session.read_text())["uploaded"] is True
    assert again.exit_codes[AGAIN] == EXIT_OK


def _restart_midway(until_done):
    restarted_at: list[float] = []

    async def restart(f: Formation) -> None:
        await f.until(lambda f: all(f.status(i).round >= 8 for i in IDS))
        assert not any(f.status(i).committed for i in IDS)
        f.kill(AGAIN)
        f.start_again(AGAIN)
        restarted_at.append(f.now)
        await f.until(until_done)
        restarted_at.append(f.now)

    return restart, restarted_at


def _midway_formation(tmp_path: Path) -> Formation:
    return Formation(
        SCENARIO, tmp_path, key=KEY, round_period_s=0.1, peer_timeout_s=1.5, round_timeout_s=2.0
    )


def test_killed_while_the_formation_plans_it_rejoins_in_a_new_epoch(tmp_path):
    restart, restarted_at = _restart_midway(lambda f: f.all_phase("committed"))
    form = _midway_formation(tmp_path)
    form.run(until=lambda f: len(restarted_at) == 2, script=restart)
    numbers = {form.status(i).epoch for i in IDS}
    assert len(numbers) == 1 and numbers.pop() >= 1  # one new epoch, numbered alike
    expected = epoch_plan(SCENARIO, IDS, 1)  # the whole formation, as a fresh start plans it
    for uid in IDS:
        plan = form.plan(uid)
        assert plan["members"] == list(IDS) and plan["x"] == expected
    st = form.status(AGAIN)
    assert st.error is None and st.joined_s is not None
    assert form.exit_codes == dict.fromkeys(IDS, EXIT_OK)


def test_not_taken_back_it_says_so_in_one_line_within_the_timeouts(tmp_path, monkeypatch):
    monkeypatch.setattr(membership, "REJOINS_PER_MEMBER", 0)  # the others never take it back
    survivors = [i for i in IDS if i != AGAIN]
    restart, restarted_at = _restart_midway(lambda f: AGAIN in f.exit_codes)
    form = _midway_formation(tmp_path)
    form.run(
        until=lambda f: f.all_phase("committed", ids=survivors) and len(restarted_at) == 2,
        script=restart,
    )
    st = form.status(AGAIN)
    assert st.phase == "failed" and "cannot rejoin" in (st.error or "")
    assert "\n" not in (st.error or "")
    assert form.exit_codes[AGAIN] == EXIT_CANNOT_REJOIN
    waited = restarted_at[1] - restarted_at[0]  # peer + round timeout + the others' build
    assert waited < 1.5 + 2.0 + REJOIN_BUILD_S + 0.5
    assert not (form.state_dir / f"{SCENARIO.name}-uav{AGAIN}-plan.json").exists()
    expected = epoch_plan(SCENARIO, survivors, 1)
    for uid in survivors:
        plan = form.plan(uid)
        assert plan["members"] == survivors and plan["x"] == expected
        assert form.exit_codes[uid] == EXIT_OK


def test_its_state_lost_after_the_commit_it_adopts_the_formations_plan(tmp_path):
    started: list[bool] = []

    async def restart(f: Formation) -> None:
        await f.until(lambda f: f.all_phase("committed"))
        f.kill(AGAIN)
        started.append(True)
        for leftover in f.state_dir.glob(f"{SCENARIO.name}-uav{AGAIN}-*"):
            leftover.unlink()
        f.start_again(AGAIN)

    form = Formation(SCENARIO, tmp_path, key=KEY)
    form.run(
        until=lambda f: (
            bool(started)
            and f.nodes[AGAIN].plan is not None
            and f.status(AGAIN).phase == "committed"
        ),
        script=restart,
    )
    mine, theirs = form.plan(AGAIN), form.plan(IDS[0])
    assert mine["x"] == theirs["x"] and mine["plan_digest"] == theirs["plan_digest"]
    assert mine["committed_by"] == AGAIN and mine["members"] == list(IDS)
    assert form.status(AGAIN).committed and form.status(AGAIN).joined_s is None
    assert form.exit_codes == dict.fromkeys(IDS, EXIT_OK)


def test_taking_a_member_back_numbers_the_epoch_alike_whether_it_was_lost_or_not():
    from links.mesh.wire import Envelope

    def beat(j, phase):
        return Envelope("m", j, "beat", 1, 1, {"phase": phase}, epoch=0)

    noticed, not_yet = membership.Membership(1, (1, 2, 3)), membership.Membership(2, (1, 2, 3))
    noticed.lose({3})  # one node had found UAV 3 silent, the other not yet
    beats = {3: beat(3, membership.REJOINING)}
    for m in (noticed, not_yet):
        back, gone = m.rejoining(beats, {3: 10.0}, 10.5, 1.5)
        assert (back, gone) == ({3}, set())
        m.take_back(back)
        assert m.members == (1, 2, 3) and m.epoch_number == 2
        assert m.rejoining(beats, {3: 10.0}, 10.5, 1.5) == (set(), set())  # once a life
    assert not_yet.rejoining(beats, {3: 10.0}, 20.0, 1.5) == (set(), set())  # stale beat
    m = membership.Membership(1, (1, 2, 3))
    for _ in range(membership.REJOINS_PER_MEMBER):  # it restarts again and again
        m.rejoining({3: beat(3, "planning")}, {3: 10.0}, 10.5, 1.5)  # a new life
        back, _ = m.rejoining(beats, {3: 10.0}, 10.5, 1.5)
        m.take_back(back)
    m.rejoining({3: beat(3, "planning")}, {3: 10.0}, 10.5, 1.5)
    assert m.rejoining(beats, {3: 10.0}, 10.5, 1.5) == (set(), {3})  # too often: lost
