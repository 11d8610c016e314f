"""The node's vehicle side, in process with in-memory vehicles: the cold-start wait
with progress, the identity it speaks with, the heading it sends, and the check a
restarted node makes of the mission its vehicle already holds."""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
from pathlib import Path

import pymap3d
import pytest

from links.mavlink.codec import dialect
from links.mavlink.mock.config import MockConfig, Persona
from links.mavlink.mock.memory import ManualClock, MemoryVehicle
from planner.errors import PlannerError
from planner.plan.read import load_plan
from planner.runtime.node.options import NodeOptions
from planner.runtime.node.vehicle import VehicleAdapter
from planner.scenario import load_scenario

M = dialect
SCENARIO = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios" / "altitude-exp1.toml"


def plan_with_target(plan_file, plan_uav):
    """The conftest plan with a target 400 m north of the origin, on the ground."""
    doc = {
        "origin": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0},
        "target_enu_m": [0.0, 400.0, 0.0],
        "uavs": [plan_uav(1, (150.0, 300.0, 60.0), 0), plan_uav(2, (-250.0, 120.0, 60.0), 0)],
    }
    return load_plan(plan_file(doc))


def adapter(config: MockConfig, **options) -> tuple[VehicleAdapter, MemoryVehicle]:
    clock = ManualClock()
    box: dict[str, MemoryVehicle] = {}

    def factory() -> MemoryVehicle:
        box["v"] = MemoryVehicle(config, clock=clock)
        return box["v"]

    a = VehicleAdapter(factory, NodeOptions(node_id=1, **options), load_scenario(SCENARIO))
    asyncio.run(a.connect())
    return a, box["v"]


@pytest.mark.parametrize("persona", ["ardupilot", "px4"])
def test_a_restarted_node_finds_the_flying_mission_matches_the_plan(
    plan_file, plan_uav, persona
) -> None:
    plan = plan_with_target(plan_file, plan_uav)
    a, v = adapter(MockConfig(persona=Persona.named(persona)), heading="target")
    assert asyncio.run(a.upload(plan)) == (4 if persona == "ardupilot" else 3)
    v.start_mission()
    for _ in range(60):  # a minute of flight: it is no longer where it climbed
        v.clock.sleep(1.0)
        v.connection.pump()
    check = asyncio.run(a.check_mission(plan))
    assert check.matches, check.differences
    assert check.items[0].command == M.MAV_CMD_NAV_TAKEOFF
    assert v.autopilot.mission_server.uploads_completed == 1  # the check uploaded nothing
    moved_m = pymap3d.geodetic2aer(
        v.autopilot.lat_deg,
        v.autopilot.lon_deg,
        v.autopilot.alt_m,
        check.items[0].lat_deg,
        check.items[0].lon_deg,
        v.autopilot.alt_m,
    )[2]
    assert moved_m > 50.0  # a mission rebuilt from where it is now would differ


def test_a_mission_that_differs_from_the_plan_is_reported(plan_file, plan_uav) -> None:
    plan = plan_with_target(plan_file, plan_uav)
    a, v = adapter(MockConfig(persona=Persona.ardupilot()))
    asyncio.run(a.upload(plan))
    stored = v.autopilot.mission
    stored[2] = dataclasses.replace(stored[2], x=stored[2].x + 1000)  # the slot moved ~11 m
    check = asyncio.run(a.check_mission(plan))
    assert not check.matches and any("item 1: x" in d for d in check.differences)


def test_an_empty_or_long_mission_differs(plan_file, plan_uav) -> None:
    plan = plan_with_target(plan_file, plan_uav)
    a, v = adapter(MockConfig(persona=Persona.px4()))
    check = asyncio.run(a.check_mission(plan))
    assert not check.matches and "no mission" in check.differences[0]
    v.autopilot.mission = [
        dataclasses.replace(v.autopilot.mission_server.home_item(), seq=i) for i in range(40)
    ]
    check = asyncio.run(a.check_mission(plan))
    assert not check.matches and "holds 40 items" in check.differences[0]


def test_the_heading_faces_the_target_on_both_autopilots(plan_file, plan_uav) -> None:
    plan = plan_with_target(plan_file, plan_uav)
    slot = plan.uav(1)
    tgt = pymap3d.enu2geodetic(
        *plan.target_enu_m, plan.origin.lat_deg, plan.origin.lon_deg, plan.origin.alt_m
    )
    az = pymap3d.geodetic2aer(*tgt, slot.lat_deg, slot.lon_deg, slot.alt_m)[0] % 360.0
    for persona in ("ardupilot", "px4"):
        a, v = adapter(
            MockConfig(persona=Persona.named(persona), speed_h_mps=50.0),
            heading="target",
            boresight_deg=90.0,
        )
        asyncio.run(a.upload(plan))
        v.start_mission()
        for _ in range(300):  # until it holds at the slot (the loiter)
            v.clock.sleep(1.0)
            v.connection.pump()
            if v.autopilot.mission[v.autopilot.current].command == M.MAV_CMD_NAV_LOITER_UNLIM:
                break
        v.clock.sleep(1.0)
        v.connection.pump()
        assert v.autopilot.heading_deg == pytest.approx((az - 90.0) % 360.0, abs=1e-4), persona


def test_the_cold_start_wait_reports_progress_and_is_bounded(caplog) -> None:
    config = MockConfig(
        persona=Persona.ardupilot(), position_fix_after_s=40.0, drift_before_fix=True
    )
    with caplog.at_level(logging.INFO, logger="parallax.node"):
        a, v = adapter(config, ready_timeout_s=60.0)
    assert 40.0 <= v.clock() < 42.0  # it waited for the fix, in virtual time
    waits = [r.getMessage() for r in caplog.records if "waiting for" in r.getMessage()]
    assert len(waits) >= 7 and "estimator to know its position" in waits[0]  # every 5 s
    assert not math.isclose(a.info["position"]["lat_deg"], 0.0, abs_tol=1e-3)  # no drift
    assert v.source == (1, M.MAV_COMP_ID_ONBOARD_COMPUTER)  # the vehicle's id, comp 191
    with pytest.raises(PlannerError, match=r"vehicle not ready.*estimator"):
        adapter(dataclasses.replace(config, position_fix_after_s=1e9), ready_timeout_s=60.0)
