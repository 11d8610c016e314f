"""What the mock says about itself: the telemetry messages it builds and when it streams them.

The builders take the state they report and a codec with no file (they do no I/O);
:class:`StreamRates` keeps the period of each streamed message, as
``MAV_CMD_SET_MESSAGE_INTERVAL`` sets it.
"""

from __future__ import annotations

import math
from typing import Any

from links.mavlink.autopilots import Autopilot
from links.mavlink.codec import Message, dialect
from links.mavlink.items import deg_to_e7
from links.mavlink.mock.config import MockConfig
from links.mavlink.mock.flight import Geodetic

_M = dialect
_NO_HEADING_CDEG = 65535  # GLOBAL_POSITION_INT.hdg when the heading is unknown


def heartbeat(
    mav: Any, autopilot: Autopilot, *, armed: bool, flying: bool, custom_mode: int
) -> Message:
    """HEARTBEAT of a quadrotor running ``autopilot`` in ``custom_mode``."""
    base = _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        base |= _M.MAV_MODE_FLAG_SAFETY_ARMED
    if flying:
        base |= _M.MAV_MODE_FLAG_AUTO_ENABLED
    family = (
        _M.MAV_AUTOPILOT_ARDUPILOTMEGA if autopilot is Autopilot.ARDUPILOT else _M.MAV_AUTOPILOT_PX4
    )
    status = _M.MAV_STATE_ACTIVE if flying else _M.MAV_STATE_STANDBY
    return mav.heartbeat_encode(_M.MAV_TYPE_QUADROTOR, family, base, custom_mode, status)


def global_position(
    mav: Any, here: Geodetic | None, home_alt_amsl_m: float, time_boot_s: float
) -> Message:
    """GLOBAL_POSITION_INT at ``here``; all zeros (ArduPilot before its EKF origin is
    set) when ``here`` is None."""
    ms = int(time_boot_s * 1000) & 0xFFFFFFFF
    if here is None:
        return mav.global_position_int_encode(ms, 0, 0, 0, 0, 0, 0, 0, _NO_HEADING_CDEG)
    return mav.global_position_int_encode(
        ms,
        deg_to_e7(here.lat_deg),
        deg_to_e7(here.lon_deg),
        round(here.alt_amsl_m * 1000),
        round((here.alt_amsl_m - home_alt_amsl_m) * 1000),
        0,
        0,
        0,
        _NO_HEADING_CDEG,
    )


def home_position(mav: Any, home: Geodetic) -> Message:
    """HOME_POSITION at ``home`` (identity attitude quaternion, no approach vector)."""
    return mav.home_position_encode(
        deg_to_e7(home.lat_deg),
        deg_to_e7(home.lon_deg),
        round(home.alt_amsl_m * 1000),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
    )


def autopilot_version(mav: Any, sysid: int) -> Message:
    """AUTOPILOT_VERSION announcing MISSION_INT, MAVLINK2, COMMAND_INT and global targets."""
    caps = (
        _M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | _M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | _M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | _M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    )
    return mav.autopilot_version_encode(caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, sysid)


class StreamRates:
    """The period of every streamed message, and which are due.

    Args:
        config: the vehicle (its heartbeat and position periods).
        now: start time, seconds; every stream is due at once.
    """

    def __init__(self, config: MockConfig, now: float) -> None:
        self.periods_s: dict[int, float] = {
            _M.MAVLINK_MSG_ID_HEARTBEAT: config.heartbeat_s,
            _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: config.position_s,
            _M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
            _M.MAVLINK_MSG_ID_HOME_POSITION: 5.0,
        }
        self._next_s: dict[int, float] = dict.fromkeys(self.periods_s, now)

    def set_interval(self, msg_id: int, interval_us: float, now: float) -> None:
        """``MAV_CMD_SET_MESSAGE_INTERVAL``: -1 stops the stream, 0 restores the default
        (here: none), a positive interval in µs sets the period from now."""
        if interval_us < 0:
            self.periods_s[msg_id] = math.inf
        elif interval_us == 0:
            self.periods_s.pop(msg_id, None)
        else:
            self.periods_s[msg_id] = interval_us / 1e6
            self._next_s[msg_id] = now

    def due(self, now: float) -> list[int]:
        """The ids of the messages to stream now (each is then due a period later)."""
        out = []
        for msg_id, period in self.periods_s.items():
            if math.isfinite(period) and now >= self._next_s.get(msg_id, now):
                self._next_s[msg_id] = now + period
                out.append(msg_id)
        return out
