"""A ground station that attaches late still sees the whole consensus of the epoch: each
node keeps its rounds (bounded) and its info answer carries them."""

from __future__ import annotations

from pathlib import Path

from inprocess import Formation

from planner.apps.web.state import LiveState
from planner.runtime.groundstation import Observer, clean_history
from planner.runtime.node.status import HISTORY_ROUNDS, NodeStatus
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"


def test_a_committed_node_answers_every_round_of_its_epoch(tmp_path) -> None:
    scenario = load_scenario(SCENARIOS / "altitude-exp1.toml")
    form = Formation(scenario, tmp_path, link_loss=0.1)
    form.run(until=lambda f: f.all_phase("committed", "verified"))
    for uid in scenario.uav_ids:
        node = form.nodes[uid]
        info = node._info()
        rows = clean_history(info["history"])
        assert info["epoch"] == node.status.epoch
        rounds = [r[0] for r in rows]
        assert rounds == list(range(1, node.status.round + 1)), uid  # every round, in order
        assert node.status.commit_round in rounds
        assert all(r[1] is not None for r in rows)  # the local cost of every round
        assert any(r[3] is not None for r in rows)  # the disagreement once neighbours were heard


def test_history_is_bounded_and_the_global_cost_lands_on_its_round() -> None:
    st = NodeStatus()
    for t in range(1, HISTORY_ROUNDS + 50):
        st.round, st.local_cost, st.disagreement = t, 100.0 + t, 1.0 / t
        st.record_round()
    st.record_global_cost(42.0)
    rows = st.history_rows()
    assert len(rows) == HISTORY_ROUNDS
    assert rows[0][0] == 50 and rows[-1] == [st.round, 100.0 + st.round, 42.0, 1.0 / st.round]
    assert all(r[2] is None for r in rows[:-1])


def _info(epoch: int, rows) -> dict:
    return {"epoch": epoch, "history": rows}


def test_the_page_and_the_observer_backfill_what_they_missed_once() -> None:
    scenario = load_scenario(SCENARIOS / "altitude-exp1.toml")
    state = LiveState(mission=scenario.name, members=scenario.uav_ids)
    state.update_status(1, {"phase": "planning", "round": 7, "epoch": 0})  # attached at 7
    rows = [[t, 10.0 * t, None, 0.5**t] for t in range(1, 8)]
    assert state.backfill(1, _info(0, rows)) == 6  # rounds 1..6; 7 came live
    assert state.backfill(1, _info(0, rows)) == 0  # nothing twice
    assert state.backfill(1, _info(1, rows)) == 0  # another epoch's rounds are not ours
    msg, _, _ = state.update(0, 0)
    assert sorted(r[1] for r in msg["history"] if r[0] == 1) == list(range(1, 8))

    obs = Observer(scenario, bus=None)  # type: ignore[arg-type]
    obs.statuses[2] = {"epoch": 0, "round": 3}
    obs.history.append((2, 3, 30.0, None, 0.125))
    assert obs.backfill(2, _info(0, rows[:3])) == 2
    assert sorted(h[1] for h in obs.history if h[0] == 2) == [1, 2, 3]


def test_malformed_history_is_left_out() -> None:
    bad = [
        [1, 2.0],
        ["x", 1.0, 2.0, 3.0],
        [True, 1.0, 2.0, 3.0],
        [-1, 1.0, 2.0, 3.0],
        "row",
        [2, float("nan"), "a", 1e308 * 10],
    ]
    assert clean_history(bad) == [(2, None, None, None)]
    assert clean_history({"not": "a list"}) == []


def test_a_verified_node_keeps_its_vehicle_position_fresh(tmp_path) -> None:
    """The ground station's *flying* and *on station* come from the position in each
    node's info answer: after the upload the node keeps reading it from its vehicle."""
    from links.mavlink.mock.config import MockConfig
    from planner.core.frames import enu_to_geodetic

    scenario = load_scenario(SCENARIOS / "altitude-exp1.toml")
    vehicles = {}
    for uid in scenario.uav_ids:
        lat, lon, _ = enu_to_geodetic(scenario.uav(uid).initial_enu_m, scenario.origin)
        vehicles[uid] = MockConfig(
            sysid=uid,
            home_lat_deg=float(lat),
            home_lon_deg=float(lon),
            home_alt_m=scenario.origin.alt_m,
        )
    form = Formation(scenario, tmp_path, vehicles=vehicles)
    moved: dict[int, tuple[float, float, float]] = {}

    async def fly(f: Formation) -> None:
        await f.until(lambda f: f.all_phase("verified"))
        for uid, mock in f.mocks.items():  # as if each had climbed 120 m and gone 300 m east
            e = mock.flight.enu_m
            mock.flight.enu_m, mock.flight._here = (e[0] + 300.0, e[1], e[2] + 120.0), None
            here = mock.flight.here
            moved[uid] = (here.lat_deg, here.lon_deg, here.alt_amsl_m)

    def fresh(f: Formation) -> bool:
        if len(moved) < len(scenario.uav_ids):
            return False
        for uid, (_lat, lon, alt) in moved.items():
            p = (f.nodes[uid].vehicle.info or {}).get("position") or {}
            if abs(p.get("alt_amsl_m", 0.0) - alt) > 0.5 or abs(p.get("lon_deg", 0) - lon) > 1e-6:
                return False
        return True

    form.run(until=fresh, script=fly)
    for uid in scenario.uav_ids:
        assert form.nodes[uid]._info()["vehicle_state"]["position"]["relative_alt_m"] > 100.0
