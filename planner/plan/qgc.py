"""QGroundControl ``.plan`` export of a vehicle's mission.

The format, as QGroundControl documents it (Plan File Format, developer guide):

- top level: ``fileType`` = ``"Plan"``, ``version`` = 1, ``groundStation``, ``mission``,
  ``geoFence`` (``circles``, ``polygons``, ``version`` 2), ``rallyPoints`` (``points``,
  ``version`` 2);
- ``mission``: ``version`` = 2, ``firmwareType`` (``MAV_AUTOPILOT``), ``vehicleType``
  (``MAV_TYPE``), ``cruiseSpeed`` and ``hoverSpeed`` (m/s), ``plannedHomePosition``
  ``[lat_deg, lon_deg, alt_amsl_m]``, ``items``;
- each item a ``SimpleItem``: ``autoContinue`` (bool), ``command`` (``MAV_CMD``),
  ``doJumpId`` (1-based), ``frame`` (``MAV_FRAME``; QGC stores the non-INT number since
  its params hold degrees), ``params`` (7 values: param1..4, latitude and longitude in
  degrees, altitude in metres; NaN is written as ``null``), ``type`` = ``"SimpleItem"``.

Only the real mission items are exported (not ArduPilot's home item: QGC adds home
from ``plannedHomePosition`` itself).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from links.mavlink.autopilots import Autopilot
from links.mavlink.items import MissionItem, canonical_frame
from links.mavlink.link import HomePosition

_M = mavutil.mavlink

FIRMWARE_TYPE = {
    Autopilot.ARDUPILOT: _M.MAV_AUTOPILOT_ARDUPILOTMEGA,
    Autopilot.PX4: _M.MAV_AUTOPILOT_PX4,
    Autopilot.GENERIC: _M.MAV_AUTOPILOT_GENERIC,
}


def _json_number(value: float) -> float | None:
    return None if math.isnan(value) else float(value)


def simple_item(item: MissionItem, jump_id: int) -> dict[str, Any]:
    """One mission item as a QGC ``SimpleItem``."""
    return {
        "autoContinue": bool(item.autocontinue),
        "command": int(item.command),
        "doJumpId": int(jump_id),
        "frame": canonical_frame(item.frame),
        "params": [
            _json_number(item.param1),
            _json_number(item.param2),
            _json_number(item.param3),
            _json_number(item.param4),
            item.lat_deg,
            item.lon_deg,
            float(item.z),
        ],
        "type": "SimpleItem",
    }


def plan_document(
    items: Sequence[MissionItem],
    home: HomePosition,
    *,
    autopilot: Autopilot = Autopilot.PX4,
    vehicle_type: int = _M.MAV_TYPE_QUADROTOR,
    cruise_speed_mps: float = 15.0,
    hover_speed_mps: float = 5.0,
) -> dict[str, Any]:
    """The ``.plan`` JSON document (a dict) for ``items`` flown from ``home``."""
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_TYPE[autopilot],
            "vehicleType": int(vehicle_type),
            "cruiseSpeed": float(cruise_speed_mps),
            "hoverSpeed": float(hover_speed_mps),
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_amsl_m],
            "items": [simple_item(it, i + 1) for i, it in enumerate(items)],
        },
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }


def write_plan(
    path: str | Path,
    items: Sequence[MissionItem],
    home: HomePosition,
    *,
    autopilot: Autopilot = Autopilot.PX4,
    **options: Any,
) -> Path:
    """Write the ``.plan`` file; returns its path."""
    p = Path(path)
    doc = plan_document(items, home, autopilot=autopilot, **options)
    p.write_text(json.dumps(doc, indent=4, allow_nan=False) + "\n", encoding="utf-8")
    return p
