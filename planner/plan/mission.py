"""From a plan's UAV slot to the MAVLink mission that UAV flies.

The mission (three items, in the altitude frame the autopilot is asked to use):

1. change altitude to the slot's layer altitude over the vehicle's current position
   (``MAV_CMD_NAV_TAKEOFF`` when the vehicle is on the ground, else
   ``MAV_CMD_NAV_WAYPOINT``), so that no UAV crosses another layer while moving
   sideways;
2. ``MAV_CMD_NAV_WAYPOINT`` to the slot at that altitude;
3. ``MAV_CMD_NAV_LOITER_UNLIM`` at the slot: hold there.

Altitude frames:

- ``"relative"``: ``MAV_FRAME_GLOBAL_RELATIVE_ALT_INT``, ``z = alt_amsl − home_amsl``;
- ``"amsl"``: ``MAV_FRAME_GLOBAL_INT``, ``z = alt_amsl``.

Plan files (JSON): ``parallax plan --json`` writes ``origin`` and top-level ``uavs``;
``parallax check --json`` writes ``origin`` and ``paper_optimum.uavs``. :func:`parse_plan`
accepts both (top-level ``uavs`` first) and refuses a plan marked ``converged: false``,
strictly: every UAV entry has exactly the fields
``id``, ``layer``, ``enu_m``, ``lat_deg``, ``lon_deg``, ``alt_m`` (metres AMSL),
``sigma_rad``, and its geodetic slot must agree with ``enu_m`` about ``origin`` (pymap3d).
Errors are :class:`~planner.errors.ScenarioError` naming the field.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pymap3d
from pymavlink import mavutil

from links.mavlink.items import MissionItem, canonical_frame, deg_to_e7
from links.mavlink.link import GlobalPosition, HomePosition, valid_position
from planner.core.frames import GeodeticOrigin
from planner.errors import PlannerError, ScenarioError

_M = mavutil.mavlink

AltitudeFrame = Literal["relative", "amsl"]
ALTITUDE_FRAMES: dict[str, int] = {
    "relative": _M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    "amsl": _M.MAV_FRAME_GLOBAL_INT,
}
UAV_FIELDS = ("id", "layer", "enu_m", "lat_deg", "lon_deg", "alt_m", "sigma_rad")
ORIGIN_FIELDS = ("lat_deg", "lon_deg", "alt_m")
SLOT_AGREEMENT_M = 0.5
"""How far a UAV's ``lat_deg``/``lon_deg``/``alt_m`` may be from ``origin + enu_m``."""
ON_GROUND_BELOW_M = 1.0
"""Below this height above home a vehicle counts as on the ground (takeoff first)."""


class MissionBuildError(PlannerError, ValueError):
    """A mission cannot be built (e.g. the vehicle reported no valid position)."""


# ---------------------------------------------------------------------------------------
# Plan files
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanUav:
    """One UAV's slot in a plan: ENU metres about the plan origin, and the same point
    geodetically (degrees, metres AMSL)."""

    id: int
    layer: int
    enu_m: tuple[float, float, float]
    lat_deg: float
    lon_deg: float
    alt_m: float
    sigma_rad: float


@dataclass(frozen=True)
class Plan:
    """A committed plan: its origin and its UAV slots (sorted by id)."""

    origin: GeodeticOrigin
    uavs: tuple[PlanUav, ...]

    def uav(self, uav_id: int) -> PlanUav:
        """The slot of UAV ``uav_id``.

        Raises:
            ScenarioError: no UAV of that id (field ``uavs``).
        """
        for u in self.uavs:
            if u.id == uav_id:
                return u
        ids = ", ".join(str(u.id) for u in self.uavs)
        raise ScenarioError("uavs", f"no UAV with id {uav_id} (ids: {ids})")


def _number(value: Any, field: str, *, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(field, f"expected a number, got {type(value).__name__}")
    if integer and not isinstance(value, int):
        raise ScenarioError(field, f"expected an integer, got {value!r}")
    if not math.isfinite(value):
        raise ScenarioError(field, f"must be finite, got {value!r}")
    return value


def _exact_keys(obj: Any, field: str, keys: Sequence[str]) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise ScenarioError(field, f"expected an object, got {type(obj).__name__}")
    missing = [k for k in keys if k not in obj]
    if missing:
        raise ScenarioError(f"{field}.{missing[0]}", "missing")
    unknown = sorted(set(obj) - set(keys))
    if unknown:
        raise ScenarioError(f"{field}.{unknown[0]}", "unknown key")
    return obj


def _lat_lon(d: dict[str, Any], field: str) -> tuple[float, float]:
    lat = _number(d["lat_deg"], f"{field}.lat_deg")
    lon = _number(d["lon_deg"], f"{field}.lon_deg")
    if not -90.0 <= lat <= 90.0:
        raise ScenarioError(f"{field}.lat_deg", f"{lat} outside [-90, 90]")
    if not -180.0 <= lon <= 180.0:
        raise ScenarioError(f"{field}.lon_deg", f"{lon} outside [-180, 180]")
    return lat, lon


def parse_plan(data: Any) -> Plan:
    """Validate a decoded plan JSON document (pure).

    Raises:
        ScenarioError: the first problem, with its field path (``uavs[2].alt_m``,
            ``paper_optimum.uavs[0].enu_m``, ``origin.lat_deg``…).
    """
    if not isinstance(data, dict):
        raise ScenarioError("(plan)", f"expected a JSON object, got {type(data).__name__}")
    if data.get("converged") is False:
        raise ScenarioError(
            "converged", "the plan was not committed (converged: false); refusing to fly it"
        )
    if "origin" not in data:
        raise ScenarioError("origin", "missing")
    origin_d = _exact_keys(data["origin"], "origin", ORIGIN_FIELDS)
    olat, olon = _lat_lon(origin_d, "origin")
    origin = GeodeticOrigin(olat, olon, _number(origin_d["alt_m"], "origin.alt_m"))
    if "uavs" in data:
        uavs_raw, base = data["uavs"], "uavs"
    elif isinstance(data.get("paper_optimum"), dict) and "uavs" in data["paper_optimum"]:
        uavs_raw, base = data["paper_optimum"]["uavs"], "paper_optimum.uavs"
    else:
        raise ScenarioError("uavs", "missing (neither uavs nor paper_optimum.uavs)")
    if not isinstance(uavs_raw, list) or not uavs_raw:
        raise ScenarioError(base, "expected a non-empty list of UAV entries")
    uavs: list[PlanUav] = []
    seen: set[int] = set()
    for i, raw in enumerate(uavs_raw):
        field = f"{base}[{i}]"
        d = _exact_keys(raw, field, UAV_FIELDS)
        uid = int(_number(d["id"], f"{field}.id", integer=True))
        if uid in seen:
            raise ScenarioError(f"{field}.id", f"duplicate UAV id {uid}")
        seen.add(uid)
        layer = int(_number(d["layer"], f"{field}.layer", integer=True))
        if layer < 0:
            raise ScenarioError(f"{field}.layer", f"must be >= 0, got {layer}")
        enu = d["enu_m"]
        if not isinstance(enu, list) or len(enu) != 3:
            raise ScenarioError(f"{field}.enu_m", "expected [east, north, up] in metres")
        enu_t = tuple(_number(v, f"{field}.enu_m[{k}]") for k, v in enumerate(enu))
        lat, lon = _lat_lon(d, field)
        alt = _number(d["alt_m"], f"{field}.alt_m")
        sigma = _number(d["sigma_rad"], f"{field}.sigma_rad")
        if sigma <= 0:
            raise ScenarioError(f"{field}.sigma_rad", f"must be > 0, got {sigma}")
        e, n, u = pymap3d.geodetic2enu(lat, lon, alt, origin.lat_deg, origin.lon_deg, origin.alt_m)
        off = math.dist((float(e), float(n), float(u)), enu_t)
        if off > SLOT_AGREEMENT_M:
            raise ScenarioError(
                f"{field}.lat_deg",
                f"lat_deg/lon_deg/alt_m are {off:.2f} m from origin + enu_m "
                f"(allowed {SLOT_AGREEMENT_M} m)",
            )
        uavs.append(PlanUav(uid, layer, enu_t, lat, lon, alt, sigma))  # type: ignore[arg-type]
    return Plan(origin, tuple(sorted(uavs, key=lambda u: u.id)))


def load_plan(path: str | Path) -> Plan:
    """Read and validate a plan JSON file (see :func:`parse_plan`).

    Raises:
        ScenarioError: unreadable file, invalid JSON (field ``(file)``), or a bad field.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError("(file)", f"cannot read {p}: {exc.strerror or exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError("(file)", f"{p} is not JSON: {exc}") from exc
    return parse_plan(data)


# ---------------------------------------------------------------------------------------
# Altitude frames and geodesy
# ---------------------------------------------------------------------------------------


def mav_frame(altitude_frame: str) -> int:
    """``"relative"`` → MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, ``"amsl"`` → MAV_FRAME_GLOBAL_INT."""
    try:
        return ALTITUDE_FRAMES[altitude_frame]
    except KeyError:
        raise ScenarioError(
            "altitude_frame", f"{altitude_frame!r} is not one of {', '.join(ALTITUDE_FRAMES)}"
        ) from None


def altitude_to_frame(alt_amsl_m: float, frame: int, home_amsl_m: float) -> float:
    """An AMSL altitude as the ``z`` of ``frame``: ``z = alt_amsl − home_amsl`` (relative)
    or ``z = alt_amsl`` (global), metres."""
    f = canonical_frame(frame)
    if f == _M.MAV_FRAME_GLOBAL_RELATIVE_ALT:
        return alt_amsl_m - home_amsl_m
    if f == _M.MAV_FRAME_GLOBAL:
        return alt_amsl_m
    raise MissionBuildError(f"unsupported altitude frame {frame}")


def altitude_from_frame(z_m: float, frame: int, home_amsl_m: float) -> float:
    """Inverse of :func:`altitude_to_frame`: the AMSL altitude in metres."""
    f = canonical_frame(frame)
    if f == _M.MAV_FRAME_GLOBAL_RELATIVE_ALT:
        return z_m + home_amsl_m
    if f == _M.MAV_FRAME_GLOBAL:
        return z_m
    raise MissionBuildError(f"unsupported altitude frame {frame}")


def enu_to_item(
    enu_m: Sequence[float],
    origin: GeodeticOrigin,
    *,
    home_amsl_m: float,
    altitude_frame: str = "relative",
    command: int = _M.MAV_CMD_NAV_WAYPOINT,
    seq: int = 0,
) -> MissionItem:
    """An ENU point (metres about ``origin``) as a mission item at that point.

    ``pymap3d.enu2geodetic`` gives latitude, longitude and height (same datum as
    ``origin.alt_m``: AMSL); latitude/longitude are rounded to 1e-7 degree.
    """
    e, n, u = (float(v) for v in enu_m)
    lat, lon, alt = pymap3d.enu2geodetic(e, n, u, origin.lat_deg, origin.lon_deg, origin.alt_m)
    frame = mav_frame(altitude_frame)
    return MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        x=deg_to_e7(float(lat)),
        y=deg_to_e7(float(lon)),
        z=altitude_to_frame(float(alt), frame, home_amsl_m),
    )


def item_to_enu(item: MissionItem, origin: GeodeticOrigin, *, home_amsl_m: float) -> np.ndarray:
    """The ENU point (metres about ``origin``, shape ``(3,)``) a mission item stands for."""
    alt = altitude_from_frame(item.z, item.frame, home_amsl_m)
    e, n, u = pymap3d.geodetic2enu(
        item.lat_deg, item.lon_deg, alt, origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return np.array([float(e), float(n), float(u)])


# ---------------------------------------------------------------------------------------
# The mission
# ---------------------------------------------------------------------------------------


def build_mission(
    uav: PlanUav,
    position: GlobalPosition,
    home: HomePosition,
    *,
    altitude_frame: str = "relative",
    takeoff: bool | None = None,
    loiter_radius_m: float = 0.0,
) -> tuple[MissionItem, ...]:
    """The three-item mission of ``uav`` (see the module docstring).

    Args:
        uav: the slot (``lat_deg``, ``lon_deg``, ``alt_m`` AMSL are used).
        position: the vehicle's current position (never (0, 0)).
        home: the vehicle's home (its AMSL altitude is the reference of ``"relative"``).
        altitude_frame: ``"relative"`` or ``"amsl"``.
        takeoff: first item is NAV_TAKEOFF (True) or NAV_WAYPOINT (False); None decides
            from ``position.relative_alt_m < ON_GROUND_BELOW_M``.
        loiter_radius_m: NAV_LOITER_UNLIM radius (param3); 0 lets the autopilot choose.

    Raises:
        MissionBuildError: invalid position or home.
    """
    if not valid_position(position.lat_deg, position.lon_deg):
        raise MissionBuildError(
            f"vehicle position ({position.lat_deg}, {position.lon_deg}) is not valid; "
            "refusing to build waypoints from it"
        )
    if not valid_position(home.lat_deg, home.lon_deg) or not math.isfinite(home.alt_amsl_m):
        raise MissionBuildError(f"vehicle home {home} is not valid")
    frame = mav_frame(altitude_frame)
    z = altitude_to_frame(uav.alt_m, frame, home.alt_amsl_m)
    if altitude_frame == "relative" and z <= 0:
        raise MissionBuildError(
            f"UAV {uav.id}: layer altitude {uav.alt_m:.1f} m AMSL is not above home "
            f"({home.alt_amsl_m:.1f} m AMSL)"
        )
    if takeoff is None:
        takeoff = position.relative_alt_m < ON_GROUND_BELOW_M
    climb_cmd = _M.MAV_CMD_NAV_TAKEOFF if takeoff else _M.MAV_CMD_NAV_WAYPOINT
    here_x, here_y = deg_to_e7(position.lat_deg), deg_to_e7(position.lon_deg)
    slot_x, slot_y = deg_to_e7(uav.lat_deg), deg_to_e7(uav.lon_deg)
    return (
        MissionItem(0, frame, climb_cmd, current=1, x=here_x, y=here_y, z=z),
        MissionItem(1, frame, _M.MAV_CMD_NAV_WAYPOINT, x=slot_x, y=slot_y, z=z),
        MissionItem(
            2, frame, _M.MAV_CMD_NAV_LOITER_UNLIM, param3=loiter_radius_m, x=slot_x, y=slot_y, z=z
        ),
    )
