"""A node started again, in process (memory mesh, virtual time): after the commit it
resumes its stored plan without re-planning anybody; killed during its upload it uploads
again and verifies; killed while the formation plans it says in one line that it cannot
rejoin and exits 3 while the others plan around it; with its state lost after the
commit it adopts the plan the others committed."""

from __future__ import annotations

import json
from pathlib import Path

from inprocess import Formation

from links.mavlink.mock.config import MockConfig, Persona
from planner.assemble import build_epoch
from planner.core.frames import enu_to_geodetic
from planner.runtime.node import EXIT_OK
from planner.runtime.node.service import EXIT_CANNOT_REJOIN
from planner.runtime.simulate import simulate
from planner.scenario import Scenario, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
SCENARIO = load_scenario(SCENARIOS / "altitude-exp1.toml")
IDS = tuple(sorted(SCENARIO.uav_ids))
KEY = bytes.fromhex("3c" * 32)
AGAIN = IDS[2]


def _mock(uid: int, scenario: Scenario) -> MockConfig:
    lat, lon, _ = enu_to_geodetic(scenario.uav(uid).initial_enu_m, scenario.origin)
    return MockConfig(
        sysid=uid,
        persona=Persona.ardupilot() if uid % 2 else Persona.px4(),
        home_lat_deg=float(lat),
        home_lon_deg=float(lon),
        home_alt_m=scenario.origin.alt_m,
    )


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
    vehicles = {uid: _mock(uid, SCENARIO) for uid in IDS}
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


def test_killed_while_the_formation_plans_it_cannot_rejoin_and_says_so(tmp_path):
    survivors = [i for i in IDS if i != AGAIN]
    restarted_at: list[float] = []

    async def restart(f: Formation) -> None:
        await f.until(lambda f: all(f.status(i).round >= 8 for i in IDS))
        assert not any(f.status(i).committed for i in IDS)
        f.kill(AGAIN)
        f.start_again(AGAIN)
        restarted_at.append(f.now)
        await f.until(lambda f: AGAIN in f.exit_codes)
        restarted_at.append(f.now)

    form = Formation(
        SCENARIO, tmp_path, key=KEY, round_period_s=0.1, peer_timeout_s=1.5, round_timeout_s=2.0
    )
    form.run(
        until=lambda f: f.all_phase("committed", ids=survivors) and AGAIN in f.exit_codes,
        script=restart,
    )
    st = form.status(AGAIN)
    assert st.phase == "failed" and "cannot rejoin" in (st.error or "")
    assert "\n" not in (st.error or "")
    assert form.exit_codes[AGAIN] == EXIT_CANNOT_REJOIN
    assert restarted_at[1] - restarted_at[0] < 1.5  # within the peer timeout
    assert not (form.state_dir / f"{SCENARIO.name}-uav{AGAIN}-plan.json").exists()
    epoch = build_epoch(SCENARIO, survivors, 1)
    expected = simulate(
        epoch.problem, epoch.schedule, epoch.config, max_rounds=epoch.max_rounds, record=False
    ).x
    assert expected is not None
    for uid in survivors:
        plan = form.plan(uid)
        assert plan["members"] == survivors and plan["x"] == [float(v) for v in expected]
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
