"""Who the link says it is (a companion computer by default), when a position may be
used (the readiness rule), and every URL form users type."""

from __future__ import annotations

import pytest

from links.mavlink.codec import codec, dialect
from links.mavlink.errors import NoPositionError
from links.mavlink.identity import Identity
from links.mavlink.link import upload_and_verify
from links.mavlink.mavsdk_backend import MavsdkVehicle
from links.mavlink.mock.config import MockConfig, Persona
from links.mavlink.mock.memory import ManualClock, MemoryVehicle
from links.mavlink.readiness import Readiness
from links.mavlink.timing import Timeouts
from links.mavlink.urls import parse_url
from links.mavlink.vehicle import PymavlinkVehicle

M = dialect
V = codec(3, M.MAV_COMP_ID_AUTOPILOT1)  # builds the vehicle's messages


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_the_link_speaks_as_the_vehicles_companion_computer(mock_vehicle, backend) -> None:
    mock = mock_vehicle("udpin", sysid=7, persona=Persona.px4())
    if backend == "mavsdk":
        v = MavsdkVehicle.connect(mock.mavsdk_url, heartbeat_timeout_s=10)
    else:
        v = PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=10)
    with v:
        assert v.info.system_id == 7
        v.position(10.0)  # the link in use (pymavlink sends its heartbeat while it reads)
        got = mock.wait_until(lambda ap: (7, 191) in ap.heard, timeout_s=10)
        assert got, mock.autopilot.heard
    assert mock.autopilot.heard[(7, 191)] == M.MAV_TYPE_ONBOARD_CONTROLLER
    assert (255, 190) not in mock.autopilot.heard  # never a ground station


def test_a_ground_station_identity_can_be_chosen() -> None:
    v = MemoryVehicle(MockConfig(sysid=4), identity=Identity.ground_station())
    v.receive(1.5)
    assert v.source == (255, 190) and v.autopilot.heard[(255, 190)] == M.MAV_TYPE_GCS
    assert MemoryVehicle(MockConfig(sysid=4), identity=Identity(42, 200)).source == (42, 200)
    with pytest.raises(ValueError, match=r"1\.\.255"):
        Identity(0)


def gps(fix: int):
    return V.gps_raw_int_encode(0, fix, 473977420, 85455940, 488000, 100, 100, 0, 0, 10)


def pos(lat_e7: int, lon_e7: int, alt_mm: int, rel_mm: int):
    return V.global_position_int_encode(0, lat_e7, lon_e7, alt_mm, rel_mm, 0, 0, 0, 0)


def home(alt_mm: int = 488100):
    return V.home_position_encode(473977420, 85455940, alt_mm, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)


def test_arduplanes_cold_start_is_refused_until_its_ekf_uses_gps() -> None:
    """The sequence measured on ArduPlane 4.7 SITL (see docs/mavlink.md)."""
    r = Readiness()
    for msg in (gps(0), pos(0, 0, -230, -235), pos(1046, -60, 10, 17), pos(3188, -194, -240, -241)):
        r.update(msg)
    assert r.ready() is None and "3D GPS fix" in r.waiting_for()
    r.update(V.ekf_status_report_encode(0x400, 0, 0, 0, 0, 0))  # uninitialised
    r.update(gps(6))
    r.update(home())
    r.update(pos(473977419, 85455940, -270, -279))  # fix, but 0 m AMSL under a 488 m home
    assert r.ready() is None and "estimator" in r.waiting_for()
    r.update(V.ekf_status_report_encode(0x33F, 0, 0, 0, 0, 0))
    r.update(pos(473977419, 85455940, -270, -279))
    assert r.ready() is None and "agrees with home" in r.waiting_for()
    r.update(pos(473977418, 85455941, 488090, -3))
    got = r.ready()
    assert got is not None and got[0].alt_amsl_m == pytest.approx(488.09)


def test_px4s_estimator_flags_and_a_2d_fix() -> None:
    r = Readiness()
    r.update(gps(2))
    r.update(home())
    r.update(pos(473977420, 85455940, 488100, 0))
    assert r.ready() is None and "fix type 2" in r.waiting_for()
    r.update(V.estimator_status_encode(0, 0x3FF, 0, 0, 0, 0, 0, 0, 0, 0))  # PX4 1.17 SIH
    r.update(pos(473977420, 85455940, 488100, 0))
    assert r.ready() is not None  # the estimator knows its position: enough without GPS
    r.update(V.estimator_status_encode(0, 0x3FF | M.ESTIMATOR_GPS_GLITCH, 0, 0, 0, 0, 0, 0, 0, 0))
    r.update(pos(473977420, 85455940, 488100, 0))
    assert r.ready() is None


def test_the_wait_is_bounded_and_says_what_is_missing() -> None:
    clock = ManualClock()
    v = MemoryVehicle(MockConfig(position_fix_after_s=1e9), clock=clock)
    lines: list[str] = []
    with pytest.raises(NoPositionError, match=r"still waiting for a 3D GPS fix \(fix type 1\)"):
        v.wait_ready(60.0, lines.append)
    assert 60.0 <= clock() < 61.0
    assert len(lines) == 11 and lines[0].endswith("(5 s of 60 s)")


@pytest.mark.parametrize("pattern", ["repeat", "cycle"])
def test_no_request_pattern_outlives_the_deadline(pattern) -> None:
    """Simulated: with no cap on resends, a vehicle that asks and asks again still
    cannot keep the upload going past its deadline (it did for an hour before)."""
    from links.mavlink.mock.config import Faults

    t = Timeouts(item_resends=10**6)
    clock = ManualClock()
    faults = Faults(requests=pattern, delay_s=0.05)  # each request 50 ms after our item
    v = MemoryVehicle(MockConfig(faults=faults), clock=clock, timeouts=t)
    from links.mavlink.items import MissionItem

    items = [
        MissionItem(
            i, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_WAYPOINT, x=473977420, y=85455940, z=500.0
        )
        for i in range(3)
    ]
    start = clock()
    with pytest.raises(Exception, match="deadline passed") as info:
        upload_and_verify(v, items)
    assert clock() - start == pytest.approx(t.deadline_for(3), abs=0.1)
    assert "of 3 items asked for" in str(info.value)


@pytest.mark.parametrize(
    ("url", "scheme", "pymavlink", "mavsdk"),
    [
        ("udp:127.0.0.1:14550", "udpin", "udpin:127.0.0.1:14550", "udpin://127.0.0.1:14550"),
        ("udp://127.0.0.1:14540", "udpin", "udpin:127.0.0.1:14540", "udpin://127.0.0.1:14540"),
        ("udpbcast:10.0.0.255:14550", "udpbcast", "udpbcast:10.0.0.255:14550", None),
        ("tcp://127.0.0.1:5760", "tcp", "tcp:127.0.0.1:5760", "tcpout://127.0.0.1:5760"),
        ("/dev/ttyAMA0,921600", "serial", "/dev/ttyAMA0", "serial:///dev/ttyAMA0:921600"),
        ("/dev/ttyACM0", "serial", "/dev/ttyACM0", "serial:///dev/ttyACM0:57600"),
        ("COM3", "serial", "COM3", "serial://COM3:57600"),
        ("serial:///dev/ttyUSB0:115200", "serial", "/dev/ttyUSB0", "serial:///dev/ttyUSB0:115200"),
        ("serial://COM4:57600", "serial", "COM4", "serial://COM4:57600"),
        ("udpin://:14540", "udpin", "udpin:0.0.0.0:14540", "udpin://0.0.0.0:14540"),
    ],
)
def test_every_form_users_type(url, scheme, pymavlink, mavsdk) -> None:
    from links.mavlink.errors import UrlError

    parsed = parse_url(url)
    assert parsed.scheme == scheme and parsed.pymavlink() == pymavlink
    if mavsdk is None:
        with pytest.raises(UrlError, match="no UDP broadcast"):
            parsed.mavsdk()
    else:
        assert parsed.mavsdk() == mavsdk
        assert parse_url(mavsdk) == parsed
