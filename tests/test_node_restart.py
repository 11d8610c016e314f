"""A node restarted after its commit, in process (memory mesh, mock vehicles, virtual
time): it finds its stored plan, reads the vehicle's mission back, and leaves a flying
mission that is the plan's alone (no upload, status verified, exit 0); a vehicle whose
mission is not the plan's gets the plan's mission again."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from inprocess import Formation, mock_at_home

from planner.runtime.node import EXIT_OK
from planner.scenario import Scenario, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"


def _committed_and_flying(tmp_path: Path) -> tuple[Scenario, Formation]:
    """Every node committed and verified; then each vehicle flies its mission a minute."""
    scenario = load_scenario(SCENARIOS / "altitude-exp1.toml")
    vehicles = {uid: mock_at_home(uid, scenario) for uid in scenario.uav_ids}
    form = Formation(scenario, tmp_path, vehicles=vehicles)
    form.run(until=lambda f: f.all_phase("verified", "failed"))
    assert form.exit_codes == dict.fromkeys(form.ids, EXIT_OK)
    for uid, mock in form.mocks.items():
        mock.flying = True
        for _ in range(60):
            form.clocks[uid].advance(1.0)
            mock.tick(form.clocks[uid]())
    return scenario, form


def test_a_restarted_node_leaves_the_flying_mission_alone(tmp_path) -> None:
    scenario, first = _committed_and_flying(tmp_path)
    uid = scenario.uav_ids[0]
    mock = first.mocks[uid]
    flown = list(mock.mission)
    seq_before = mock.current
    assert seq_before >= 1  # on its way: past the home / take-off
    again = Formation(scenario, tmp_path, ids=[uid], vehicles_of=first)
    phases: list[str] = []

    def seen(f: Formation) -> bool:
        phases.append(f.status(uid).phase)
        return phases[-1] in ("verified", "failed")

    again.run(until=seen)
    st = again.status(uid)
    assert phases[-1] == "verified" and "joining" not in phases and "uploading" not in phases
    assert st.verified is True and st.error is None
    assert st.committed and st.plan_digest == first.status(uid).plan_digest
    assert mock.mission_server.uploads_completed == 1  # only the first run's upload
    assert mock.mission == flown and mock.flying and mock.current >= seq_before
    assert again.nodes[uid].plan is not None and again.exit_codes[uid] == EXIT_OK
    assert again.nodes[uid].plan.uav(uid) == first.nodes[uid].plan.uav(uid)


def test_a_vehicle_holding_another_mission_gets_the_stored_plans_mission_again(
    tmp_path,
) -> None:
    """The stored plan checks out but the vehicle flies something else: the node uploads
    the plan's mission again and verifies it (no new plan: its peers have committed)."""
    scenario, first = _committed_and_flying(tmp_path)
    uid = scenario.uav_ids[0]
    mock = first.mocks[uid]
    changed = list(mock.mission)
    changed[-1] = dataclasses.replace(changed[-1], x=changed[-1].x + 5000)  # ~55 m away
    mock.mission = changed
    again = Formation(scenario, tmp_path, ids=[uid], vehicles_of=first, join_timeout_s=5.0)
    phases: list[str] = []

    def seen(f: Formation) -> bool:
        phases.append(f.status(uid).phase)
        return phases[-1] in ("verified", "failed")

    again.run(until=seen)
    st = again.status(uid)
    assert "joining" not in phases and phases[-1] == "verified"
    assert st.verified is True and st.plan_digest == first.status(uid).plan_digest
    assert mock.mission_server.uploads_completed == 2 and mock.mission != changed
    assert again.exit_codes[uid] == EXIT_OK
