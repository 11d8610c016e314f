"""Plan files → missions: geodesy, altitude frames, the three items, strict loading."""

from __future__ import annotations

import json
import math

import numpy as np
import pymap3d
import pytest
from pymavlink import mavutil

from links.mavlink.items import MissionItem, e7_to_deg
from links.mavlink.link import GlobalPosition, HomePosition
from planner.core.frames import GeodeticOrigin
from planner.errors import ScenarioError
from planner.plan.mission import (
    MissionBuildError,
    altitude_from_frame,
    altitude_to_frame,
    build_mission,
    enu_to_item,
    item_to_enu,
)
from planner.plan.read import load_plan, parse_plan

M = mavutil.mavlink
ORIGIN = GeodeticOrigin(47.397742, 8.545594, 488.0)
HOME = HomePosition(47.397742, 8.545594, 488.0)
# WGS-84
A, F = 6378137.0, 1 / 298.257223563
E2 = F * (2 - F)


def test_known_value_north_offset() -> None:
    """1 km north: latitude grows by 1000 / (M(φ) + h) (meridian radius at height h),
    height by ≈ d²/2R."""
    phi = math.radians(ORIGIN.lat_deg)
    m_radius = A * (1 - E2) / (1 - E2 * math.sin(phi) ** 2) ** 1.5
    item = enu_to_item((0.0, 1000.0, 0.0), ORIGIN, home_amsl_m=488.0, altitude_frame="amsl")
    assert e7_to_deg(item.x) == pytest.approx(
        ORIGIN.lat_deg + math.degrees(1000 / (m_radius + ORIGIN.alt_m)), abs=2e-7
    )
    assert e7_to_deg(item.y) == pytest.approx(ORIGIN.lon_deg, abs=1e-7)
    assert item.z - 488.0 == pytest.approx(1000**2 / (2 * m_radius), abs=0.01)  # ≈ 0.0785 m


def test_known_value_east_offset() -> None:
    """1 km east: longitude grows by 1000 / ((N(φ) + h) cos φ) (prime vertical radius)."""
    phi = math.radians(ORIGIN.lat_deg)
    n_radius = A / math.sqrt(1 - E2 * math.sin(phi) ** 2)
    item = enu_to_item((1000.0, 0.0, 0.0), ORIGIN, home_amsl_m=488.0)
    dlon = math.degrees(1000 / ((n_radius + ORIGIN.alt_m) * math.cos(phi)))
    assert e7_to_deg(item.y) == pytest.approx(ORIGIN.lon_deg + dlon, abs=2e-7)


@pytest.mark.parametrize("frame", ["relative", "amsl"])
def test_against_pymap3d(frame: str) -> None:
    enu = (-3210.5, 2750.25, 812.0)
    lat, lon, alt = pymap3d.enu2geodetic(*enu, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    item = enu_to_item(enu, ORIGIN, home_amsl_m=500.0, altitude_frame=frame)
    assert item.x == round(lat * 1e7) and item.y == round(lon * 1e7)
    if frame == "relative":
        assert item.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        assert item.z == pytest.approx(alt - 500.0)
    else:
        assert item.frame == M.MAV_FRAME_GLOBAL_INT
        assert item.z == pytest.approx(alt)


@pytest.mark.parametrize(
    "frame",
    [
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        M.MAV_FRAME_GLOBAL_INT,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        M.MAV_FRAME_GLOBAL,
    ],
)
def test_altitude_frames_invert(frame: int) -> None:
    z = altitude_to_frame(1234.5, frame, home_amsl_m=488.0)
    assert altitude_from_frame(z, frame, 488.0) == pytest.approx(1234.5)
    relative = frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    assert z == pytest.approx(746.5 if relative else 1234.5)


def test_round_trip_enu_item_enu() -> None:
    rng = np.random.default_rng(4)
    for frame in ("relative", "amsl"):
        for enu in rng.uniform([-5000, -5000, 20], [5000, 5000, 3000], size=(200, 3)):
            item = enu_to_item(enu, ORIGIN, home_amsl_m=470.0, altitude_frame=frame)
            back = item_to_enu(item, ORIGIN, home_amsl_m=470.0)
            assert math.hypot(*(back[:2] - enu[:2])) < 0.02
            assert abs(back[2] - enu[2]) < 0.01


def test_round_trip_survives_ardupilot_storage() -> None:
    """Read back as the non-INT frame with centimetre altitude: still within tolerance."""
    enu = (812.3, -95.7, 333.333)
    item = enu_to_item(enu, ORIGIN, home_amsl_m=488.0)
    stored = MissionItem(
        item.seq,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        item.command,
        x=item.x,
        y=item.y,
        z=round(item.z, 2),
    )
    back = item_to_enu(stored, ORIGIN, home_amsl_m=488.0)
    assert np.allclose(back, enu, atol=0.01)


def uav_doc(plan_uav, **change):
    d = {
        "origin": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0},
        "uavs": [plan_uav(1, (100.0, 200.0, 60.0)), plan_uav(2, (-300.0, 50.0, 120.0), 1)],
    }
    d["uavs"][0].update(change)
    return d


def test_build_mission_climb_then_slot_then_hold(plan_uav) -> None:
    plan = parse_plan(uav_doc(plan_uav))
    uav = plan.uav(1)
    here = GlobalPosition(47.3970, 8.5440, 488.0 + 15.0, 15.0)
    items = build_mission(uav, here, HOME)
    assert [i.command for i in items] == [
        M.MAV_CMD_NAV_WAYPOINT,
        M.MAV_CMD_NAV_WAYPOINT,
        M.MAV_CMD_NAV_LOITER_UNLIM,
    ]
    assert (items[0].x, items[0].y) == (473970000, 85440000)  # over the current position
    assert {(i.x, i.y) for i in items[1:]} == {(round(uav.lat_deg * 1e7), round(uav.lon_deg * 1e7))}
    assert [i.z for i in items] == pytest.approx([uav.alt_m - 488.0] * 3)
    assert {i.frame for i in items} == {M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
    amsl = build_mission(uav, here, HOME, altitude_frame="amsl")
    assert [i.z for i in amsl] == pytest.approx([uav.alt_m] * 3)
    assert amsl[0].frame == M.MAV_FRAME_GLOBAL_INT


def test_on_the_ground_the_climb_is_a_takeoff(plan_uav) -> None:
    uav = parse_plan(uav_doc(plan_uav)).uav(2)
    items = build_mission(uav, GlobalPosition(47.3970, 8.5440, 488.2, 0.2), HOME)
    assert items[0].command == M.MAV_CMD_NAV_TAKEOFF
    assert items[0].z == pytest.approx(uav.alt_m - 488.0)


def test_relative_altitude_uses_home_not_origin(plan_uav) -> None:
    uav = parse_plan(uav_doc(plan_uav)).uav(1)
    high_home = HomePosition(47.397742, 8.545594, 500.0)
    items = build_mission(uav, GlobalPosition(47.3970, 8.5440, 520.0, 20.0), high_home)
    assert items[1].z == pytest.approx(uav.alt_m - 500.0)


def test_zero_position_is_refused(plan_uav) -> None:
    uav = parse_plan(uav_doc(plan_uav)).uav(1)
    with pytest.raises(MissionBuildError, match="not valid"):
        build_mission(uav, GlobalPosition(0.0, 0.0, 0.0, 0.0), HOME)


def test_layer_below_home_is_refused(plan_uav) -> None:
    uav = parse_plan(uav_doc(plan_uav)).uav(1)
    with pytest.raises(MissionBuildError, match="not above home"):
        build_mission(uav, GlobalPosition(47.3, 8.5, 900.0, 10.0), HomePosition(47.3, 8.5, 900.0))


def test_check_json_shape_is_accepted(plan_uav, tmp_path) -> None:
    doc = uav_doc(plan_uav)
    check = {
        "scenario": "x",
        "origin": doc["origin"],
        "paper_optimum": {"uavs": doc["uavs"], "x": [1]},
    }
    path = tmp_path / "check.json"
    path.write_text(json.dumps(check))
    plan = load_plan(path)
    assert [u.id for u in plan.uavs] == [1, 2]


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"alt_m": "high"}, "uavs[0].alt_m"),
        ({"lat_deg": 91.0}, "uavs[0].lat_deg"),
        ({"sigma_rad": -1.0}, "uavs[0].sigma_rad"),
        ({"id": True}, "uavs[0].id"),
        ({"enu_m": [1.0, 2.0]}, "uavs[0].enu_m"),
        ({"colour": "red"}, "uavs[0].colour"),
        ({"alt_m": 700.0}, "uavs[0].lat_deg"),  # disagrees with origin + enu_m
        ({"id": 2}, "uavs[1].id"),  # duplicate, found at the second entry
    ],
)
def test_bad_plan_fields_are_named(plan_uav, change, field) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_plan(uav_doc(plan_uav, **change))
    assert info.value.field == field


def test_uncommitted_plan_is_refused(plan_uav) -> None:
    doc = uav_doc(plan_uav)
    assert parse_plan({**doc, "converged": True}).uavs
    with pytest.raises(ScenarioError) as info:
        parse_plan({**doc, "converged": False})
    assert info.value.field == "converged"


def test_missing_uav_and_bad_file(plan_uav, tmp_path) -> None:
    plan = parse_plan(uav_doc(plan_uav))
    with pytest.raises(ScenarioError, match="no UAV with id 9"):
        plan.uav(9)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ScenarioError, match="not JSON"):
        load_plan(bad)
    with pytest.raises(ScenarioError) as info:
        parse_plan({"origin": {"lat_deg": 1, "lon_deg": 2, "alt_m": 3}})
    assert info.value.field == "uavs"


# -- heading ---------------------------------------------------------------------------


def _target_doc(plan_uav) -> dict:
    return {
        "origin": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0},
        "target_enu_m": [0.0, 2000.0, 0.0],  # 2 km north of the origin
        "uavs": [plan_uav(1, (1000.0, 0.0, 60.0), 0)],  # 1 km east of it
    }


def test_hold_leaves_every_yaw_nan(plan_uav) -> None:
    uav = parse_plan(_target_doc(plan_uav)).uav(1)
    items = build_mission(uav, GlobalPosition(47.3970, 8.5440, 488.2, 0.2), HOME)
    assert len(items) == 3 and all(math.isnan(i.param4) for i in items)


@pytest.mark.parametrize("boresight", [0.0, 90.0])
def test_facing_the_target_on_px4_and_on_ardupilot(plan_uav, boresight) -> None:
    from links.mavlink.autopilots import Autopilot
    from planner.plan.mission import Heading, target_geodetic

    plan = parse_plan(_target_doc(plan_uav))
    uav = plan.uav(1)
    target = target_geodetic(plan.target_enu_m, plan.origin)
    here = GlobalPosition(47.3970, 8.5440, 488.2, 0.2)
    heading = Heading("target", boresight_deg=boresight)
    # from 1 km east to 2 km north: the target bears north-west, atan2(-1000, 2000)
    expected = (math.degrees(math.atan2(-1000.0, 2000.0)) - boresight) % 360.0
    px4 = build_mission(uav, here, HOME, heading=heading, target=target, autopilot=Autopilot.PX4)
    assert len(px4) == 3 and math.isnan(px4[0].param4)
    assert px4[1].param4 == pytest.approx(expected, abs=0.05)  # ENU north vs true north
    assert px4[2].param4 == px4[1].param4
    ap = build_mission(
        uav, here, HOME, heading=heading, target=target, autopilot=Autopilot.ARDUPILOT
    )
    assert [i.command for i in ap][2:] == [M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_CONDITION_YAW]
    assert all(math.isnan(i.param4) for i in ap[:3])  # ArduPilot keeps no param4 there
    assert ap[3].param1 == pytest.approx(px4[1].param4)
    assert ap[3].param4 == 0.0  # absolute


def test_fixed_heading_and_bad_headings(plan_uav) -> None:
    from planner.plan.mission import Heading

    uav = parse_plan(_target_doc(plan_uav)).uav(1)
    here = GlobalPosition(47.3970, 8.5440, 488.2, 0.2)
    items = build_mission(uav, here, HOME, heading=Heading.parse("-90"))
    assert items[1].param4 == 270.0 and len(items) == 3
    with pytest.raises(MissionBuildError, match="needs the plan's target"):
        build_mission(uav, here, HOME, heading=Heading("target"))
    for bad in ("north", "nan", "inf"):
        with pytest.raises(ScenarioError, match=r"heading|yaw"):
            Heading.parse(bad)
