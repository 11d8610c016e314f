"""The pymavlink backend against the mock vehicle over real loopback sockets."""

from __future__ import annotations

import socket

import pytest

from links.mavlink.autopilots import Autopilot
from links.mavlink.codec import dialect
from links.mavlink.errors import (
    MavlinkTimeoutError,
    MissionMismatchError,
    MissionNackError,
    NoPositionError,
)
from links.mavlink.items import MissionItem
from links.mavlink.link import upload_and_verify
from links.mavlink.mock.config import Faults, Persona
from links.mavlink.vehicle import PymavlinkVehicle

M = dialect
PERSONAS = pytest.mark.parametrize(
    "persona", [Persona.px4(), Persona.ardupilot()], ids=["px4", "ardupilot"]
)
SCHEMES = pytest.mark.parametrize("scheme", ["udpin", "tcpin"])


def items(n: int = 3) -> list[MissionItem]:
    return [
        MissionItem(
            i,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_WAYPOINT,
            x=473977420 + 1500 * i,
            y=85455940 + 900 * i,
            z=75.25 + i,
        )
        for i in range(n)
    ]


@SCHEMES
@PERSONAS
def test_upload_read_back_compare(mock_vehicle, fast, scheme, persona) -> None:
    mock = mock_vehicle(scheme, persona=persona)
    with PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=3, timeouts=fast) as v:
        assert v.info.system_id == 1 and v.info.component_id == M.MAV_COMP_ID_AUTOPILOT1
        assert v.info.autopilot is persona.autopilot
        sent = items(5)
        got = upload_and_verify(v, sent)
        assert len(got) == 5
        with mock.lock:
            stored = list(mock.autopilot.mission)
        expected_len = 6 if persona.autopilot is Autopilot.ARDUPILOT else 5
        assert len(stored) == expected_len


@SCHEMES
@pytest.mark.parametrize("fault", ["lose_requests", "lose_items"])
def test_lossy_vehicle_still_gets_the_mission(mock_vehicle, fast, scheme, fault) -> None:
    mock = mock_vehicle(
        scheme, persona=Persona.ardupilot(), faults=Faults(**{fault: 0.3, "seed": 3})
    )
    with PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=3, timeouts=fast) as v:
        upload_and_verify(v, items(8))
    stats = mock.autopilot.stats
    assert stats["requests_lost"] + stats["items_lost"] > 0


def test_nack_error_names_result(mock_vehicle, fast) -> None:
    mock = mock_vehicle(faults=Faults(nack=M.MAV_MISSION_NO_SPACE))
    with (
        PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=3, timeouts=fast) as v,
        pytest.raises(MissionNackError) as info,
    ):
        v.upload_mission(items())
    assert info.value.result == M.MAV_MISSION_NO_SPACE
    assert "MAV_MISSION_NO_SPACE" in str(info.value)


def test_silent_vehicle_times_out_after_the_retries(mock_vehicle, fast) -> None:
    """Over a socket, the error names the bound its timers set; that the wait really lasts
    that long is measured on a virtual clock in test_mock_memory.py."""
    mock = mock_vehicle(faults=Faults(no_answer=True))
    with (
        PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=3, timeouts=fast) as v,
        pytest.raises(MavlinkTimeoutError, match="MISSION_REQUEST for item 0") as info,
    ):
        v.upload_mission(items())
    assert info.value.timeout_s == pytest.approx(fast.worst_case_silence_s)
    assert f"{fast.retries} retries" in str(info.value)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_no_vehicle_gives_heartbeat_timeout() -> None:
    with pytest.raises(MavlinkTimeoutError, match="heartbeat") as info:
        PymavlinkVehicle.connect(f"udpout:127.0.0.1:{_free_udp_port()}", heartbeat_timeout_s=0.5)
    assert info.value.timeout_s == 0.5


def test_wrong_target_system_is_not_accepted(mock_vehicle) -> None:
    mock = mock_vehicle(sysid=3)
    with pytest.raises(MavlinkTimeoutError, match="system 4"):
        PymavlinkVehicle.connect(mock.client_url, target_system=4, heartbeat_timeout_s=0.5)
    with PymavlinkVehicle.connect(mock.client_url, target_system=3, heartbeat_timeout_s=2) as v:
        assert v.info.system_id == 3


def test_zero_position_is_never_returned(mock_vehicle) -> None:
    mock = mock_vehicle(persona=Persona.ardupilot(), position_fix_after_s=2.5, position_s=0.05)
    with PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=3) as v:
        with pytest.raises(NoPositionError, match="estimator to know its position"):
            v.position(timeout_s=0.3)
        pos = v.position(timeout_s=5.0)
    assert (pos.lat_deg, pos.lon_deg) == pytest.approx((47.397742, 8.545594))
    assert pos.alt_amsl_m == pytest.approx(488.0)


def test_position_and_home(mock_vehicle) -> None:
    mock = mock_vehicle(
        home_lat_deg=-35.363261,
        home_lon_deg=149.165230,
        home_alt_m=584.0,
        start_enu_m=(10.0, 0.0, 20.0),
    )
    with PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=3) as v:
        home = v.home(timeout_s=2)
        pos = v.position(timeout_s=2)
    assert (home.lat_deg, home.lon_deg, home.alt_amsl_m) == pytest.approx(
        (-35.363261, 149.16523, 584.0)
    )
    assert pos.relative_alt_m == pytest.approx(20.0, abs=1e-3)
    assert pos.lon_deg > home.lon_deg  # 10 m east


def test_mismatch_is_detected(mock_vehicle, fast) -> None:
    """A vehicle that changes an item is caught by the comparison."""
    mock = mock_vehicle()
    with PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=3, timeouts=fast) as v:
        v.upload_mission(items())
        with mock.lock:
            m = mock.autopilot.mission
            m[1] = MissionItem(
                **{**{k: getattr(m[1], k) for k in MissionItem.__slots__}, "z": 99.0}
            )
        got = v.download_mission()
    from links.mavlink.items import compare_missions

    diffs = compare_missions(items(), list(got))
    assert diffs and "item 1: z" in diffs[0]
    assert "item 1: z" in str(MissionMismatchError(diffs))


def test_mission_start_flies_to_the_loiter(mock_vehicle, fast) -> None:
    mock = mock_vehicle(persona=Persona.ardupilot(), speed_h_mps=400.0, speed_v_mps=200.0)
    mission = [
        MissionItem(
            0,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_TAKEOFF,
            x=473977420,
            y=85455940,
            z=30.0,
        ),
        MissionItem(
            1,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_WAYPOINT,
            x=473987420,
            y=85465940,
            z=30.0,
        ),
        MissionItem(
            2,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_LOITER_UNLIM,
            x=473987420,
            y=85465940,
            z=30.0,
        ),
    ]
    with PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=3, timeouts=fast) as v:
        upload_and_verify(v, mission)
        v.start_mission()
        assert mock.wait_until(
            lambda ap: ap.current == 3 and abs(ap.lat_deg - 47.3987420) < 1e-6, timeout_s=60
        )
        pos = v.position(5)
    assert pos.lat_deg == pytest.approx(47.398742, abs=1e-5)
    assert pos.lon_deg == pytest.approx(8.546594, abs=1e-5)
    assert pos.relative_alt_m == pytest.approx(30.0, abs=0.5)
    assert mock.autopilot.current == 3  # holding at the loiter (ArduPilot numbering)


def test_vehicle_that_sends_to_a_listening_gcs(fast) -> None:
    """PX4 SITL's direction: the vehicle sends to UDP 14540+i, the GCS listens (udpin)."""
    from links.mavlink.mock.config import MockConfig
    from links.mavlink.mock.endpoint import MockVehicle

    port = _free_udp_port()
    mock = MockVehicle(f"udpout:127.0.0.1:{port}", MockConfig(heartbeat_s=0.2)).start()
    try:
        assert mock.client_url == f"udpin:127.0.0.1:{port}"
        with PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=3, timeouts=fast) as v:
            upload_and_verify(v, items(4))
    finally:
        mock.stop()


def test_refused_tcp_connection_is_a_connection_error() -> None:
    from links.mavlink.errors import MavlinkConnectionError

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound but not listening: connect is refused
        with pytest.raises(MavlinkConnectionError, match="cannot open"):
            PymavlinkVehicle.connect(f"tcp:127.0.0.1:{port}", heartbeat_timeout_s=0.5)
