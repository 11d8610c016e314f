"""The mock vehicle's own behaviour: what it imitates of ArduPilot and PX4."""

from __future__ import annotations

import dataclasses
import time

import pytest

from links.mavlink.codec import dialect, mavutil
from links.mavlink.errors import CommandError
from links.mavlink.mock.autopilot import MockAutopilot
from links.mavlink.mock.config import Faults, MockConfig, Persona
from links.mavlink.mock.memory import ManualClock, MemoryVehicle

M = dialect


@pytest.fixture
def gcs_for():
    conns = []

    def connect(mock):
        c = mavutil.mavlink_connection(mock.client_url, source_system=255, source_component=190)
        conns.append(c)
        c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        return c

    try:
        yield connect
    finally:
        for c in conns:
            c.close()


def wait(conn, kind: str, timeout: float = 30.0, **fields):
    """The next ``kind`` message with ``fields``; the timeout only guards against a hang."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if m is not None and all(getattr(m, k) == v for k, v in fields.items()):
            return m
    return None


@pytest.mark.parametrize("scheme", ["udpin", "tcpin"])
def test_heartbeat_from_component_1_and_autopilot_version(mock_vehicle, gcs_for, scheme) -> None:
    mock = mock_vehicle(scheme, sysid=7, persona=Persona.ardupilot(), heartbeat_s=0.2)
    c = gcs_for(mock)
    hb = wait(c, "HEARTBEAT")
    assert hb is not None and (hb.get_srcSystem(), hb.get_srcComponent()) == (7, 1)
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 magic byte on the wire
    c.mav.command_long_send(
        7, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
    )
    ack = wait(c, "COMMAND_ACK", command=M.MAV_CMD_REQUEST_MESSAGE)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    ver = wait(c, "AUTOPILOT_VERSION")
    assert ver is not None and ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT


def test_set_message_interval_changes_the_rate() -> None:
    """Counted on the in-memory link's virtual clock, so the rate is exact, not a window
    of wall-clock time on a busy machine."""
    clock = ManualClock()
    v = MemoryVehicle(MockConfig(position_s=5.0), clock=clock)

    def positions_in(seconds: float) -> int:
        end, n = clock() + seconds, 0
        while (left := end - clock()) > 0:
            msg = v.receive(left)
            n += msg is not None and msg.get_type() == "GLOBAL_POSITION_INT"
        return n

    assert positions_in(10.0) <= 3  # 0.2 Hz
    v.set_message_interval(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 20.0)
    assert 18 <= positions_in(1.0) <= 21  # 20 Hz asked, not 0.2 Hz
    v.set_message_interval(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 0.0)  # interval -1: stop
    assert positions_in(5.0) == 0
    with pytest.raises(CommandError, match="MAV_RESULT_UNSUPPORTED"):
        v.command(31999, retries=0)  # a command the mock does not know


def count_msg(mav, n):
    return mav.mission_count_encode(1, 1, n, 0)


def test_ardupilot_asks_with_legacy_request_and_re_asks() -> None:
    ap = MockAutopilot(MockConfig(persona=Persona.ardupilot()), now=0.0)
    gcs = mavutil.mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ap.handle(rx.parse_buffer(count_msg(gcs, 3).pack(gcs))[0], 0.0)
    first = [m for m in ap.tick(0.0) if m.get_type().startswith("MISSION_REQUEST")]
    assert [m.get_type() for m in first] == ["MISSION_REQUEST"]
    assert [m for m in ap.tick(0.5) if m.get_type().startswith("MISSION_REQUEST")] == []
    again = [m for m in ap.tick(1.05) if m.get_type().startswith("MISSION_REQUEST")]
    assert [m.seq for m in again] == [0]  # re-sent after ~1 s
    assert ap.upload is not None
    out = []
    for t in range(2, 10):
        out += ap.tick(float(t))
    acks = [m for m in out if m.get_type() == "MISSION_ACK"]
    assert acks and acks[0].type == M.MAV_MISSION_OPERATION_CANCELLED  # ~8 s idle
    assert ap.upload is None


def test_px4_asks_with_request_int_and_re_asks_after_250_ms() -> None:
    ap = MockAutopilot(MockConfig(persona=Persona.px4()), now=0.0)
    gcs = mavutil.mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ap.handle(rx.parse_buffer(count_msg(gcs, 3).pack(gcs))[0], 0.0)
    assert [m.get_type() for m in ap.tick(0.0) if "REQUEST" in m.get_type()] == [
        "MISSION_REQUEST_INT"
    ]
    assert [m for m in ap.tick(0.2) if "REQUEST" in m.get_type()] == []
    again = [m for m in ap.tick(0.3) if "REQUEST" in m.get_type()]
    assert [(m.get_type(), m.seq) for m in again] == [("MISSION_REQUEST_INT", 0)]


def test_one_transfer_at_a_time() -> None:
    ap = MockAutopilot(MockConfig(persona=Persona.ardupilot()), now=0.0)
    a = mavutil.mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    b = mavutil.mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
    rx = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ap.handle(rx.parse_buffer(count_msg(a, 3).pack(a))[0], 0.0)
    ap.handle(rx.parse_buffer(count_msg(b, 3).pack(b))[0], 0.1)
    acks = [m for m in ap.tick(0.1) if m.get_type() == "MISSION_ACK"]
    assert [(m.target_system, m.type) for m in acks] == [(254, M.MAV_MISSION_DENIED)]


def test_faults_are_validated() -> None:
    with pytest.raises(ValueError, match="lose_items"):
        Faults(lose_items=1.0)
    with pytest.raises(ValueError, match="sysid"):
        MockConfig(sysid=0)
    with pytest.raises(ValueError, match="persona"):
        Persona.named("inav")


def test_kinematics_reach_the_target_at_the_set_speed() -> None:
    config = dataclasses.replace(MockConfig(), speed_h_mps=10.0, speed_v_mps=100.0)
    ap = MockAutopilot(config, now=0.0)
    from links.mavlink.items import MissionItem

    ap.mission = [
        MissionItem(
            0,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_LOITER_UNLIM,
            x=473977420 + 8993,
            y=85455940,
            z=10.0,
        )
    ]  # ≈ 100 m north
    ap.flying = True
    t = 0.0
    while t < 9.0:
        t += 0.1
        ap.tick(t)
    assert ap.lat_deg < 47.3977420 + 8993e-7 - 1e-6  # not there yet after 9 s
    while t < 11.0:
        t += 0.1
        ap.tick(t)
    assert ap.lat_deg == pytest.approx(47.3977420 + 8993e-7, abs=2e-7)
    assert ap.alt_m == pytest.approx(498.0)


def test_flight_climbs_in_place_then_reaches_the_item_exactly() -> None:
    from links.mavlink.items import MissionItem
    from links.mavlink.mock.flight import Flight, Geodetic, to_enu

    home = Geodetic(-35.363261, 149.165230, 584.0)
    flight = Flight(home, (0.0, 0.0, 0.0))
    climb = MissionItem(0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_TAKEOFF, z=30.0)
    steps = 0
    while flight.towards(0, climb, speed_h_mps=10.0, speed_v_mps=3.0, dt_s=0.1) > 0:
        steps += 1
    assert steps == pytest.approx(100, abs=1)  # 30 m at 3 m/s
    assert (flight.here.lat_deg, flight.here.lon_deg) == pytest.approx(
        (home.lat_deg, home.lon_deg), abs=1e-9
    )
    assert flight.here.alt_amsl_m == pytest.approx(614.0, abs=1e-6)
    far = MissionItem(
        1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_WAYPOINT, x=-353542610, y=1491752300, z=650.0
    )
    while flight.towards(1, far, speed_h_mps=50.0, speed_v_mps=5.0, dt_s=0.5) > 0:
        pass
    assert (flight.here.lat_deg, flight.here.lon_deg) == pytest.approx(
        (-35.354261, 149.17523), abs=1e-9
    )
    assert flight.here.alt_amsl_m == pytest.approx(650.0, abs=1e-6)
    east, north, _ = to_enu(flight.here, home)
    # 0.01° of longitude at 35.36° S is 909 m on WGS-84 (908 m on a 6371 km sphere)
    assert (east, north) == pytest.approx((909.0, 998.6), abs=0.1)


def test_mocks_on_port_zero_never_share_a_port():
    """pymavlink's udpin sets SO_REUSEADDR, with which Linux hands two sockets the same
    ephemeral port now and then (a CI demo had UAV 12's node upload to UAV 9's mock).
    600 mocks bound at once, about 6 shared ports expected without the fix."""
    from links.mavlink.mock.endpoint import MockVehicle

    mocks = [MockVehicle("udpin:127.0.0.1:0", MockConfig(sysid=1)) for _ in range(600)]
    try:
        ports = [m.open().bound_url.port for m in mocks]
    finally:
        for m in mocks:
            m.stop()
    assert 0 not in ports
    assert len(set(ports)) == len(ports)
