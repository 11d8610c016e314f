"""When a vehicle's position may be used: a 3D fix, a healthy estimator, home set.

ArduPilot reports (0, 0) until its EKF origin is set and ArduPlane a position drifting
near (0, 0) before its GPS fix; after the fix but before its EKF uses GPS, ArduPlane's
altitude is still near 0 m AMSL. :class:`Readiness` reads the messages that tell (no
I/O) and accepts a ``GLOBAL_POSITION_INT`` only when

1. ``GPS_RAW_INT.fix_type ≥ GPS_FIX_TYPE_3D_FIX``, or an estimator report says the
   absolute horizontal position is known;
2. no estimator report says otherwise: ArduPilot's ``EKF_STATUS_REPORT`` must have
   ``EKF_POS_HORIZ_ABS`` and ``EKF_POS_VERT_ABS`` without ``EKF_CONST_POS_MODE`` or
   ``EKF_UNINITIALIZED``; PX4's ``ESTIMATOR_STATUS`` ``ESTIMATOR_POS_HORIZ_ABS`` without
   ``ESTIMATOR_GPS_GLITCH`` (PX4 1.17 SIH reports 0x3ff, its constant-position bit
   included, once it flies on GPS: that bit is not read);
3. a valid ``HOME_POSITION`` has been received;
4. the position itself is finite, in range, not (0, 0), and agrees with home:
   ``|alt_amsl − relative_alt − home_amsl| ≤ HOME_AGREEMENT_M``.

:meth:`Readiness.waiting_for` says, in words, what is still missing (for progress lines
and the timeout's message).
"""

from __future__ import annotations

import math

from links.mavlink.codec import Message, dialect
from links.mavlink.items import e7_to_deg
from links.mavlink.link import GlobalPosition, HomePosition, valid_position

_M = dialect

HOME_AGREEMENT_M = 2.0
"""Largest |alt_amsl − relative_alt − home_amsl| of an accepted position, metres."""
_EKF_NEEDED = _M.EKF_POS_HORIZ_ABS | _M.EKF_POS_VERT_ABS
_EKF_BAD = _M.EKF_CONST_POS_MODE | _M.EKF_UNINITIALIZED
_ESTIMATOR_NEEDED = _M.ESTIMATOR_POS_HORIZ_ABS
_ESTIMATOR_BAD = _M.ESTIMATOR_GPS_GLITCH


def ekf_healthy(flags: int) -> bool:
    """ArduPilot's ``EKF_STATUS_REPORT.flags``: absolute position known, not in
    constant-position mode, initialised."""
    return flags & _EKF_NEEDED == _EKF_NEEDED and not flags & _EKF_BAD


def estimator_healthy(flags: int) -> bool:
    """PX4's ``ESTIMATOR_STATUS.flags``: absolute horizontal position, no GPS glitch."""
    return flags & _ESTIMATOR_NEEDED == _ESTIMATOR_NEEDED and not flags & _ESTIMATOR_BAD


def home_from_message(msg: Message) -> HomePosition | None:
    """The home of a ``HOME_POSITION`` message, or None when it is not a valid one."""
    lat, lon = e7_to_deg(msg.latitude), e7_to_deg(msg.longitude)
    if not valid_position(lat, lon):
        return None
    return HomePosition(lat, lon, msg.altitude / 1000.0)


def position_from_message(msg: Message) -> GlobalPosition:
    """The position of a ``GLOBAL_POSITION_INT`` message (unchecked)."""
    return GlobalPosition(
        e7_to_deg(msg.lat), e7_to_deg(msg.lon), msg.alt / 1000.0, msg.relative_alt / 1000.0
    )


def agrees_with_home(position: GlobalPosition, home: HomePosition) -> bool:
    """Valid, and its AMSL altitude minus its height above home is home's altitude."""
    if not valid_position(position.lat_deg, position.lon_deg):
        return False
    implied_home_m = position.alt_amsl_m - position.relative_alt_m
    return math.isfinite(implied_home_m) and abs(implied_home_m - home.alt_amsl_m) <= (
        HOME_AGREEMENT_M
    )


class Readiness:
    """What the vehicle has said about its fix, estimator and home (see the module).

    Attributes:
        fix_type: the last ``GPS_RAW_INT.fix_type`` (None: none seen).
        estimator_ok: the last estimator verdict (None: no report seen).
        estimator_flags: the flags of that report.
        home: the last valid home.
        position: the last accepted position.
        rejected: positions seen and refused.
    """

    def __init__(self) -> None:
        self.fix_type: int | None = None
        self.estimator_ok: bool | None = None
        self.estimator_flags = 0
        self.home: HomePosition | None = None
        self.position: GlobalPosition | None = None
        self.rejected = 0
        self._last_seen: GlobalPosition | None = None

    @property
    def fix_ok(self) -> bool:
        """A 3D fix, or an estimator that knows its absolute position."""
        gps = self.fix_type is not None and self.fix_type >= _M.GPS_FIX_TYPE_3D_FIX
        return (gps or bool(self.estimator_ok)) and self.estimator_ok is not False

    def update(self, msg: Message) -> None:
        """Take one message from the vehicle into account (others are ignored)."""
        kind = msg.get_type()
        if kind == "GPS_RAW_INT":
            self.fix_type = int(msg.fix_type)
        elif kind == "EKF_STATUS_REPORT":
            self.estimator_flags = int(msg.flags)
            self.estimator_ok = ekf_healthy(self.estimator_flags)
        elif kind == "ESTIMATOR_STATUS":
            self.estimator_flags = int(msg.flags)
            self.estimator_ok = estimator_healthy(self.estimator_flags)
        elif kind == "HOME_POSITION":
            self.home = home_from_message(msg) or self.home
        elif kind == "GLOBAL_POSITION_INT":
            self.consider(position_from_message(msg))

    def consider(self, position: GlobalPosition) -> bool:
        """Accept ``position`` if the vehicle is ready (see the module); True if so."""
        self._last_seen = position
        if self.fix_ok and self.home is not None and agrees_with_home(position, self.home):
            self.position = position
            return True
        self.position = None
        self.rejected += 1
        return False

    def ready(self) -> tuple[GlobalPosition, HomePosition] | None:
        """(position, home) once a position was accepted, else None."""
        if self.position is None or self.home is None:
            return None
        return self.position, self.home

    def waiting_for(self) -> str:
        """What is still missing, in words."""
        if self.estimator_ok is False:
            return f"the estimator to know its position (flags {self.estimator_flags:#x})"
        if not self.fix_ok:
            seen = "no GPS_RAW_INT yet" if self.fix_type is None else f"fix type {self.fix_type}"
            return f"a 3D GPS fix ({seen})"
        if self.home is None:
            return "home to be set (HOME_POSITION)"
        if self.position is None:
            last = self._last_seen
            if last is None:
                return "a GLOBAL_POSITION_INT"
            return (
                f"a position that agrees with home (last {last.lat_deg:.7f}, "
                f"{last.lon_deg:.7f}, {last.alt_amsl_m:.1f} m AMSL, "
                f"{last.relative_alt_m:.1f} m above a home at {self.home.alt_amsl_m:.1f} m)"
            )
        return "nothing"
