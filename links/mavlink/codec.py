"""The MAVLink 2 dialect and a codec with no file attached.

pymavlink chooses MAVLink 1 or 2 from the ``MAVLINK20`` environment variable when the
dialect is loaded. Every module of :mod:`links.mavlink` imports the dialect from here so
that the whole package speaks MAVLink 2 (MAVSDK and the ``mission_type`` field need it).

``dialect`` is pymavlink's generated module (``ardupilotmega``, a superset of
``common``): use its enums (``dialect.MAV_CMD_NAV_WAYPOINT``), never bare numbers.

:func:`codec` returns a ``MAVLink`` object with no file: it builds message objects
(``codec().mission_count_encode(...)``) and parses bytes, but does no I/O, which keeps the
protocol logic in :mod:`links.mavlink.protocol` and :mod:`links.mavlink.mock` free of
sockets.
"""

from __future__ import annotations

import os
from typing import Any

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # (must follow the environment variable)

if not mavutil.mavlink.__name__.startswith("pymavlink.dialects.v20."):
    mavutil.set_dialect(mavutil.current_dialect)

dialect: Any = mavutil.mavlink
"""pymavlink's MAVLink 2 dialect module (enums, message classes)."""

Message = Any
"""A decoded pymavlink message object (``MAVLink_message`` subclass)."""


def codec(source_system: int = 255, source_component: int | None = None) -> Any:
    """A MAVLink 2 encoder/decoder bound to no file.

    Args:
        source_system: system id written into packed messages (1..255).
        source_component: component id; defaults to ``MAV_COMP_ID_MISSIONPLANNER``.
    """
    if source_component is None:
        source_component = dialect.MAV_COMP_ID_MISSIONPLANNER
    return dialect.MAVLink(None, srcSystem=source_system, srcComponent=source_component)


def enum_name(enum: str, value: int) -> str:
    """Name of ``value`` in the dialect's enum ``enum`` (``"MAV_MISSION_NO_SPACE"``).

    Unknown values give ``"<enum>_UNKNOWN_<value>"`` rather than an exception, so an
    error message can always be written.
    """
    entry = dialect.enums.get(enum, {}).get(int(value))
    return entry.name if entry is not None else f"{enum}_UNKNOWN_{int(value)}"


def enum_value(enum: str, name: str) -> int:
    """Value of the entry ``name`` of the dialect's enum ``enum``.

    Accepts the full name (``"MAV_MISSION_NO_SPACE"``) or the part after the enum's common
    prefix (``"NO_SPACE"``), case-insensitively.

    Raises:
        ValueError: no entry of that name.
    """
    wanted = name.strip().upper()
    entries = dialect.enums.get(enum)
    if entries is None:
        raise ValueError(f"unknown enum {enum}")
    names = {e.name: v for v, e in entries.items() if not e.name.endswith("_ENUM_END")}
    if wanted in names:
        return int(names[wanted])
    for full, value in names.items():
        if full.endswith("_" + wanted):
            return int(value)
    raise ValueError(f"{name!r} is not a {enum} name (one of {', '.join(sorted(names))})")
