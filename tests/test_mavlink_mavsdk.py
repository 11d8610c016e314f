"""MAVSDK (an independent MAVLink implementation) against the mock vehicle, and the
MAVSDK backend. If the mock spoke anything but real MAVLink 2, these would fail."""

from __future__ import annotations

import asyncio

import pytest

from links.mavlink.autopilots import Autopilot
from links.mavlink.codec import dialect
from links.mavlink.errors import MavlinkTimeoutError, MissionNackError
from links.mavlink.items import MissionItem, compare_missions
from links.mavlink.link import upload_and_verify
from links.mavlink.mavsdk_backend import MavsdkVehicle
from links.mavlink.mock.config import Faults, Persona
from links.mavlink.vehicle import PymavlinkVehicle

M = dialect


def items(n: int = 3) -> list[MissionItem]:
    return [
        MissionItem(
            i,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_WAYPOINT,
            current=int(i == 0),
            x=473977420 - 2100 * i,
            y=85455940 + 1300 * i,
            z=42.5 + 2 * i,
        )
        for i in range(n)
    ]


def test_plain_mavsdk_uploads_to_the_mock_and_reads_back(mock_vehicle) -> None:
    """MAVSDK's own API, no code of ours on the client side."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.plugins.mission_raw import MissionItem as SdkItem

    mock = mock_vehicle("udpin", persona=Persona.px4())
    sent = items(4)

    async def go() -> list:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            await sdk.add_any_connection(mock.mavsdk_url)
            system = await sdk.first_autopilot(timeout_s=5.0)
            assert system is not None
            mission = MissionRawAsync(system)
            try:
                await mission.upload_mission(
                    [
                        SdkItem(
                            it.seq,
                            it.frame,
                            it.command,
                            it.current,
                            it.autocontinue,
                            it.param1,
                            it.param2,
                            it.param3,
                            it.param4,
                            it.x,
                            it.y,
                            it.z,
                            it.mission_type,
                        )
                        for it in sent
                    ]
                )
                return await mission.download_mission()
            finally:
                mission.destroy()

    got = asyncio.run(asyncio.wait_for(go(), 20))
    # what the mock stored is what MAVSDK sent
    assert compare_missions(sent, list(mock.autopilot.user_items)) == []
    assert [(g.x, g.y, round(g.z, 3)) for g in got] == [(s.x, s.y, s.z) for s in sent]


@pytest.mark.parametrize("scheme", ["udpin", "tcpin"])
@pytest.mark.parametrize("persona", [Persona.px4(), Persona.ardupilot()], ids=["px4", "ardupilot"])
def test_mavsdk_backend_upload_read_back_compare(mock_vehicle, scheme, persona) -> None:
    mock = mock_vehicle(scheme, persona=persona)
    with MavsdkVehicle.connect(mock.mavsdk_url, heartbeat_timeout_s=5) as v:
        assert v.info.autopilot is persona.autopilot
        pos = v.position(3)
        home = v.home(3)
        assert (pos.lat_deg, home.alt_amsl_m) == pytest.approx((47.397742, 488.0))
        got = upload_and_verify(v, items(5))
    assert len(got) == 5
    assert len(mock.autopilot.mission) == (6 if persona.autopilot is Autopilot.ARDUPILOT else 5)


def test_both_backends_read_the_same_mission(mock_vehicle) -> None:
    mock = mock_vehicle("udpin", persona=Persona.ardupilot())
    with MavsdkVehicle.connect(mock.mavsdk_url, heartbeat_timeout_s=5) as v:
        v.upload_mission(items(3))
        by_mavsdk = v.download_mission()
    with PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=3) as v:
        by_pymavlink = v.download_mission()
    assert compare_missions(list(by_mavsdk), list(by_pymavlink)) == []
    assert compare_missions(items(3), list(by_pymavlink)) == []


def test_mavsdk_backend_nack(mock_vehicle) -> None:
    mock = mock_vehicle("udpin", faults=Faults(nack=M.MAV_MISSION_NO_SPACE))
    with (
        MavsdkVehicle.connect(mock.mavsdk_url, heartbeat_timeout_s=5) as v,
        pytest.raises(MissionNackError, match="MAV_MISSION_NO_SPACE"),
    ):
        v.upload_mission(items())


def test_mavsdk_backend_no_vehicle_times_out() -> None:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(MavlinkTimeoutError, match="heartbeat"):
        MavsdkVehicle.connect(f"udpout://127.0.0.1:{port}", heartbeat_timeout_s=1.0)


@pytest.mark.parametrize("fault", ["lose_requests", "lose_items"])
def test_mavsdk_backend_survives_thirty_percent_loss(mock_vehicle, fault) -> None:
    mock = mock_vehicle("udpin", persona=Persona.px4(), faults=Faults(**{fault: 0.3, "seed": 2}))
    with MavsdkVehicle.connect(mock.mavsdk_url, heartbeat_timeout_s=5) as v:
        upload_and_verify(v, items(8))
    assert mock.autopilot.stats["requests_lost"] + mock.autopilot.stats["items_lost"] > 0


def test_mavsdk_backend_silent_vehicle_times_out(mock_vehicle) -> None:
    """MAVSDK's own timers end the upload (its clock cannot be injected; the time it takes
    is MAVSDK's, so it is not asserted here)."""
    mock = mock_vehicle("udpin", faults=Faults(no_answer=True))
    with (
        MavsdkVehicle.connect(mock.mavsdk_url, heartbeat_timeout_s=5) as v,
        pytest.raises(MavlinkTimeoutError, match="MAVSDK") as info,
    ):
        v.upload_mission(items())
    assert info.value.timeout_s > 0
    assert mock.autopilot.upload is None and mock.autopilot.user_items == []


@pytest.mark.parametrize("persona", [Persona.px4(), Persona.ardupilot()], ids=["px4", "ardupilot"])
def test_mavsdk_backend_start_flies(mock_vehicle, persona) -> None:
    mock = mock_vehicle("udpin", persona=persona, speed_h_mps=300.0, speed_v_mps=100.0)
    with MavsdkVehicle.connect(mock.mavsdk_url, heartbeat_timeout_s=5) as v:
        upload_and_verify(v, items(3))
        v.start_mission()
        assert mock.wait_until(lambda ap: not ap.flying, timeout_s=60)  # mission flown
    lat, lon, _ = mock.autopilot.position()
    last = items(3)[-1]
    assert (lat, lon) == pytest.approx((last.lat_deg, last.lon_deg), abs=2e-5)


def test_mavsdk_backend_target_system(mock_vehicle) -> None:
    mock = mock_vehicle("udpin", sysid=5)
    with MavsdkVehicle.connect(mock.mavsdk_url, target_system=5, heartbeat_timeout_s=5) as v:
        assert v.info.system_id == 5
    with pytest.raises(MavlinkTimeoutError, match="system 6"):
        MavsdkVehicle.connect(mock.mavsdk_url, target_system=6, heartbeat_timeout_s=1.5)
