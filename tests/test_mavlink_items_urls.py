"""Connection URLs and mission-item comparison by meaning."""

from __future__ import annotations

import dataclasses

import pytest

from links.mavlink.codec import codec, dialect, enum_name, enum_value
from links.mavlink.errors import UrlError
from links.mavlink.items import MissionItem, compare_missions, deg_to_e7, differences
from links.mavlink.urls import parse_url

M = dialect


@pytest.mark.parametrize(
    ("url", "pymavlink", "mavsdk"),
    [
        ("udpin:127.0.0.1:14550", "udpin:127.0.0.1:14550", "udpin://127.0.0.1:14550"),
        ("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14550", "udpout://127.0.0.1:14550"),
        ("tcp:127.0.0.1:5760", "tcp:127.0.0.1:5760", "tcpout://127.0.0.1:5760"),
        ("tcpin:127.0.0.1:5760", "tcpin:127.0.0.1:5760", "tcpin://127.0.0.1:5760"),
        ("udpin://127.0.0.1:14540", "udpin:127.0.0.1:14540", "udpin://127.0.0.1:14540"),
        ("tcpout://127.0.0.1:5762", "tcp:127.0.0.1:5762", "tcpout://127.0.0.1:5762"),
        ("serial:/dev/ttyUSB0:57600", "/dev/ttyUSB0", "serial:///dev/ttyUSB0:57600"),
        ("udpin:0.0.0.0:0", "udpin:0.0.0.0:0", "udpin://0.0.0.0:0"),
    ],
)
def test_urls_convert_between_spellings(url, pymavlink, mavsdk) -> None:
    parsed = parse_url(url)
    assert parsed.pymavlink() == pymavlink
    assert parsed.mavsdk() == mavsdk
    assert parse_url(parsed.mavsdk()) == parsed


@pytest.mark.parametrize(
    ("url", "reason"),
    [
        ("", "empty"),
        ("127.0.0.1:14550", "unknown pymavlink scheme"),
        ("udp6:1.2.3.4:5", "unknown pymavlink scheme 'udp6'"),
        ("udp7://1.2.3.4:5", "unknown MAVSDK scheme 'udp7'"),
        ("udpin:[::1]:14550", "IPv4 only"),
        ("/dev/ttyS0,1234", "baud rate '1234'"),
        ("ttyS0,57600", "not a serial device"),
        ("udpout:127.0.0.1", "HOST:PORT"),
        ("udpout:127.0.0.1:0", "out of range"),
        ("tcp:127.0.0.1:70000", "out of range"),
        ("tcp:127.0.0.1:http", "not a number"),
        ("tcp::5760", "missing host"),
        ("tcp:bad_host!:5760", "neither an IP"),
        ("serial:/dev/ttyUSB0:12345", "baud"),
        ("serial:ttyUSB0:57600", "not a path"),
    ],
)
def test_bad_urls_say_why(url, reason) -> None:
    with pytest.raises(UrlError, match=reason):
        parse_url(url)


def item(**change) -> MissionItem:
    base = MissionItem(
        1,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        M.MAV_CMD_NAV_WAYPOINT,
        param1=2.5,
        x=deg_to_e7(47.3977421),
        y=deg_to_e7(8.5455943),
        z=123.456,
    )
    return dataclasses.replace(base, **change)


def test_same_meaning_despite_frame_number_and_rounding() -> None:
    ardupilot = item(frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT, z=123.46, current=1)
    assert differences(item(), ardupilot) == []


@pytest.mark.parametrize(
    ("change", "what"),
    [
        ({"frame": M.MAV_FRAME_GLOBAL_INT}, "frame"),
        ({"frame": M.MAV_FRAME_GLOBAL}, "frame"),
        ({"z": 123.5}, "z"),
        ({"x": deg_to_e7(47.3977421) + 2}, "x"),
        ({"command": M.MAV_CMD_NAV_LOITER_UNLIM}, "command"),
        ({"param1": 2.6}, "param1"),
        ({"autocontinue": 0}, "autocontinue"),
    ],
)
def test_real_differences_are_found(change, what) -> None:
    diffs = differences(item(), item(**change))
    assert len(diffs) == 1 and f": {what} " in diffs[0]


def test_compare_missions_counts_items() -> None:
    assert compare_missions([item()], []) == ["item count 1 != 0"]


def test_legacy_item_message_round_trip() -> None:
    gcs, rx = codec(255, 190), codec(1, 1)
    msg = rx.parse_buffer(item().to_legacy_message(gcs, 1, 1).pack(gcs))[0]
    assert msg.get_type() == "MISSION_ITEM" and msg.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    back = MissionItem.from_message(msg)
    # float32 degrees lose precision: same meaning only within ~1 m, not 1e-7 deg
    assert abs(back.x - item().x) < 100
    msg = rx.parse_buffer(item().to_message(gcs, 1, 1).pack(gcs))[0]
    assert MissionItem.from_message(msg) == dataclasses.replace(item(), z=msg.z)


def test_enum_helpers() -> None:
    assert enum_name("MAV_MISSION_RESULT", M.MAV_MISSION_NO_SPACE) == "MAV_MISSION_NO_SPACE"
    assert enum_value("MAV_MISSION_RESULT", "no_space") == M.MAV_MISSION_NO_SPACE
    assert enum_name("MAV_MISSION_RESULT", 250) == "MAV_MISSION_RESULT_UNKNOWN_250"
    with pytest.raises(ValueError, match="not a MAV_MISSION_RESULT"):
        enum_value("MAV_MISSION_RESULT", "PLEASE")
