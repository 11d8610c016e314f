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
    mav: Any,
    here: Geodetic | None,
    home_alt_amsl_m: float,
    time_boot_s: float,
    heading_deg: float | None = None,
) -> Message:
    """GLOBAL_POSITION_INT at ``here``; all zeros (ArduPilot before its EKF origin is
    set) when ``here`` is None; ``hdg`` the heading in centidegrees (unknown: 65535)."""
    ms = int(time_boot_s * 1000) & 0xFFFFFFFF
    if here is None:
        return mav.global_position_int_encode(ms, 0, 0, 0, 0, 0, 0, 0, _NO_HEADING_CDEG)
    hdg = _NO_HEADING_CDEG if heading_deg is None else round(heading_deg % 360.0 * 100) % 36000
    return mav.global_position_int_encode(
        ms,
        deg_to_e7(here.lat_deg),
        deg_to_e7(here.lon_deg),
        round(here.alt_amsl_m * 1000),
        round((here.alt_amsl_m - home_alt_amsl_m) * 1000),
        0,
        0,
        0,
        hdg,
    )


def gps_raw(mav: Any, here: Geodetic | None, time_boot_s: float) -> Message:
    """GPS_RAW_INT: a 3D fix at ``here``, or no fix (all zeros) when ``here`` is None."""
    us = int(time_boot_s * 1e6)
    if here is None:
        return mav.gps_raw_int_encode(us, _M.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, 65535, 65535, 0, 0, 0)
    return mav.gps_raw_int_encode(
        us,
        _M.GPS_FIX_TYPE_3D_FIX,
        deg_to_e7(here.lat_deg),
        deg_to_e7(here.lon_deg),
        round(here.alt_amsl_m * 1000),
        120,
        150,
        0,
        65535,
        12,
    )


EKF_HEALTHY = (
    _M.EKF_ATTITUDE
    | _M.EKF_VELOCITY_HORIZ
    | _M.EKF_VELOCITY_VERT
    | _M.EKF_POS_HORIZ_REL
    | _M.EKF_POS_HORIZ_ABS
    | _M.EKF_POS_VERT_ABS
    | _M.EKF_PRED_POS_HORIZ_REL
    | _M.EKF_PRED_POS_HORIZ_ABS
)
"""ArduPilot's EKF flags once it uses GPS (0x33f, as measured on 4.7 SITL)."""
EKF_NO_GPS = (
    _M.EKF_ATTITUDE
    | _M.EKF_VELOCITY_HORIZ
    | _M.EKF_VELOCITY_VERT
    | (_M.EKF_POS_VERT_ABS | _M.EKF_CONST_POS_MODE)
)
"""Its flags before (0xa7: attitude, velocities, constant-position mode)."""


def ekf_status(mav: Any, healthy: bool) -> Message:
    """ArduPilot's EKF_STATUS_REPORT, with GPS in use or not."""
    return mav.ekf_status_report_encode(
        EKF_HEALTHY if healthy else EKF_NO_GPS, 0.1, 0.1, 0.1, 0.1, 0.0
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
            _M.MAVLINK_MSG_ID_GPS_RAW_INT: config.position_s,
            _M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
            _M.MAVLINK_MSG_ID_HOME_POSITION: 5.0,
        }
        if config.persona.autopilot is Autopilot.ARDUPILOT:
            self.periods_s[_M.MAVLINK_MSG_ID_EKF_STATUS_REPORT] = 1.0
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
