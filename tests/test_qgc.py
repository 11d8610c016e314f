"""The QGroundControl .plan export against the fields QGC's Plan File Format documents."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from pymavlink import mavutil

from links.mavlink.autopilots import Autopilot
from links.mavlink.link import GlobalPosition, HomePosition
from planner.plan.mission import build_mission
from planner.plan.qgc import plan_document, write_plan
from planner.plan.read import parse_plan

M = mavutil.mavlink
HOME = HomePosition(47.397742, 8.545594, 488.0)


@pytest.fixture
def mission(plan_uav):
    doc = {
        "origin": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0},
        "uavs": [plan_uav(4, (320.0, -150.0, 90.0))],
    }
    uav = parse_plan(doc).uav(4)
    return uav, build_mission(uav, GlobalPosition(47.3978, 8.5457, 488.1, 0.1), HOME)


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_plan_file_fields(tmp_path, mission, autopilot) -> None:
    uav, items = mission
    path = write_plan(tmp_path / "uav4.plan", items, HOME, autopilot=autopilot)
    doc = json.loads(path.read_text())
    assert set(doc) == {
        "fileType",
        "version",
        "groundStation",
        "mission",
        "geoFence",
        "rallyPoints",
    }
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "QGroundControl")
    m = doc["mission"]
    assert set(m) == {
        "version",
        "firmwareType",
        "vehicleType",
        "cruiseSpeed",
        "hoverSpeed",
        "plannedHomePosition",
        "items",
    }
    assert m["version"] == 2
    expected_fw = (
        M.MAV_AUTOPILOT_PX4 if autopilot is Autopilot.PX4 else M.MAV_AUTOPILOT_ARDUPILOTMEGA
    )
    assert m["firmwareType"] == expected_fw
    assert m["vehicleType"] == M.MAV_TYPE_QUADROTOR
    assert m["plannedHomePosition"] == [47.397742, 8.545594, 488.0]
    assert doc["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert doc["rallyPoints"] == {"points": [], "version": 2}
    assert len(m["items"]) == 3  # no home item, even for ArduPilot
    for i, (q, it) in enumerate(zip(m["items"], items, strict=True)):
        assert set(q) == {"autoContinue", "command", "doJumpId", "frame", "params", "type"}
        assert q["type"] == "SimpleItem" and q["doJumpId"] == i + 1 and q["autoContinue"] is True
        assert q["command"] == it.command
        assert q["frame"] == M.MAV_FRAME_GLOBAL_RELATIVE_ALT  # non-INT number: params in degrees
        assert len(q["params"]) == 7
        assert q["params"][4:] == pytest.approx([it.x / 1e7, it.y / 1e7, it.z])
    assert [q["command"] for q in m["items"]] == [
        M.MAV_CMD_NAV_TAKEOFF,
        M.MAV_CMD_NAV_WAYPOINT,
        M.MAV_CMD_NAV_LOITER_UNLIM,
    ]
    assert m["items"][1]["params"][4] == pytest.approx(uav.lat_deg, abs=1e-7)
    assert m["items"][2]["params"][6] == pytest.approx(uav.alt_m - 488.0)


def test_amsl_frame_and_nan_params(mission) -> None:
    uav, _ = mission
    items = build_mission(
        uav, GlobalPosition(47.3978, 8.5457, 600.0, 112.0), HOME, altitude_frame="amsl"
    )
    items = (dataclasses.replace(items[0], param4=math.nan), *items[1:])
    doc = plan_document(items, HOME)
    q = doc["mission"]["items"]
    assert {x["frame"] for x in q} == {M.MAV_FRAME_GLOBAL}
    assert q[0]["params"][3] is None  # NaN → null, as QGC writes it
    assert q[1]["params"][6] == pytest.approx(uav.alt_m)
    json.dumps(doc, allow_nan=False)  # strictly valid JSON


def test_the_heading_is_exported_as_it_is_uploaded(plan_uav, tmp_path) -> None:
    """Hold: every yaw null (NaN); ArduPilot facing a direction: its CONDITION_YAW item."""
    from planner.plan.mission import Heading

    doc = {
        "origin": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0},
        "uavs": [plan_uav(4, (320.0, -150.0, 90.0))],
    }
    uav = parse_plan(doc).uav(4)
    here = GlobalPosition(47.3978, 8.5457, 488.1, 0.1)
    hold = plan_document(build_mission(uav, here, HOME), HOME)["mission"]["items"]
    assert [it["params"][3] for it in hold] == [None, None, None]
    fixed = build_mission(
        uav, here, HOME, heading=Heading.parse("135"), autopilot=Autopilot.ARDUPILOT
    )
    path = write_plan(tmp_path / "uav4.plan", fixed, HOME, autopilot=Autopilot.ARDUPILOT)
    items = json.loads(path.read_text())["mission"]["items"]
    assert items[-1]["command"] == M.MAV_CMD_CONDITION_YAW and items[-1]["params"][0] == 135.0
    assert items[-1]["frame"] == M.MAV_FRAME_MISSION and len(items) == 4
