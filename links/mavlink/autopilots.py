"""What differs between autopilots in the mission protocol.

ArduPilot keeps item 0 of the mission as home and replaces whatever is uploaded there:
an upload sends a placeholder at seq 0 and the real items from seq 1, and a read-back
returns the current home (AMSL) at seq 0, which is dropped before comparing. PX4 has no
home item: the mission is uploaded and read back as it is.

Both backends (:mod:`links.mavlink.vehicle`, :mod:`links.mavlink.mavsdk_backend`) go
through :func:`to_wire` and :func:`from_wire`, so the rule lives in one place.

ArduPilot also keeps less of an item than it is sent (measured on 4.7 SITL): the yaw
(param4) of ``NAV_WAYPOINT``, ``NAV_TAKEOFF`` and ``NAV_LOITER_UNLIM`` reads back as 0
whatever was sent (NaN included), and a command without a position
(``CONDITION_YAW``) reads back in ``MAV_FRAME_GLOBAL``. :func:`as_stored` gives what a
read-back of an item should show, which is what the items are compared against; and
:func:`keeps_nav_yaw` tells the mission builder to carry a heading in a
``CONDITION_YAW`` item instead.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import replace

from links.mavlink.codec import dialect
from links.mavlink.items import MissionItem

_M = dialect


class Autopilot(enum.Enum):
    """The autopilot families the link knows."""

    ARDUPILOT = "ardupilot"
    PX4 = "px4"
    GENERIC = "generic"

    @classmethod
    def from_heartbeat(cls, autopilot: int) -> Autopilot:
        """From HEARTBEAT.autopilot (``MAV_AUTOPILOT``)."""
        if autopilot == _M.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return cls.ARDUPILOT
        if autopilot == _M.MAV_AUTOPILOT_PX4:
            return cls.PX4
        return cls.GENERIC

    @property
    def home_at_seq0(self) -> bool:
        """True when the autopilot keeps home as mission item 0."""
        return self is Autopilot.ARDUPILOT


_NAV_YAW_COMMANDS = frozenset(
    (_M.MAV_CMD_NAV_WAYPOINT, _M.MAV_CMD_NAV_TAKEOFF, _M.MAV_CMD_NAV_LOITER_UNLIM)
)
_NO_POSITION_COMMANDS = frozenset((_M.MAV_CMD_CONDITION_YAW,))


def keeps_nav_yaw(autopilot: Autopilot) -> bool:
    """True when the autopilot flies the yaw (param4) of its navigation items."""
    return autopilot is not Autopilot.ARDUPILOT


def as_stored(items: Sequence[MissionItem], autopilot: Autopilot) -> tuple[MissionItem, ...]:
    """The items as ``autopilot`` reports them on read-back (see the module)."""
    if autopilot is not Autopilot.ARDUPILOT:
        return tuple(items)
    out = []
    for it in items:
        if it.command in _NAV_YAW_COMMANDS:
            out.append(replace(it, param4=0.0))
        elif it.command in _NO_POSITION_COMMANDS:
            out.append(replace(it, frame=_M.MAV_FRAME_GLOBAL))
        else:
            out.append(it)
    return tuple(out)


def home_placeholder(template: MissionItem | None = None) -> MissionItem:
    """The item sent at seq 0 to ArduPilot, which overwrites it with home.

    A NAV_WAYPOINT in MAV_FRAME_GLOBAL_INT; its position is taken from ``template``
    (the first real item) so that even an autopilot that kept it would not fly far.
    """
    x = template.x if template else 0
    y = template.y if template else 0
    return MissionItem(
        seq=0,
        frame=_M.MAV_FRAME_GLOBAL_INT,
        command=_M.MAV_CMD_NAV_WAYPOINT,
        current=0,
        autocontinue=1,
        x=x,
        y=y,
        z=0.0,
    )


def to_wire(items: Sequence[MissionItem], autopilot: Autopilot) -> tuple[MissionItem, ...]:
    """The items as uploaded to ``autopilot``: numbered from 0, home placeholder first
    for ArduPilot."""
    real = list(items)
    if autopilot.home_at_seq0:
        real = [home_placeholder(real[0] if real else None), *real]
    return tuple(replace(it, seq=i) for i, it in enumerate(real))


def from_wire(items: Sequence[MissionItem], autopilot: Autopilot) -> tuple[MissionItem, ...]:
    """The items read back, with ArduPilot's home (seq 0) dropped, renumbered from 0."""
    real = list(items)
    if autopilot.home_at_seq0 and real and real[0].seq == 0:
        real = real[1:]
    return tuple(replace(it, seq=i) for i, it in enumerate(real))
