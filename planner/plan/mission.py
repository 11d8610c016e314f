"""From a plan's UAV slot to the MAVLink mission that UAV flies.

The mission (three items, in the altitude frame the autopilot is asked to use):

1. change altitude to the slot's layer altitude over the vehicle's current position
   (``MAV_CMD_NAV_TAKEOFF`` when the vehicle is on the ground, else
   ``MAV_CMD_NAV_WAYPOINT``), so that no UAV crosses another layer while moving
   sideways;
2. ``MAV_CMD_NAV_WAYPOINT`` to the slot at that altitude;
3. ``MAV_CMD_NAV_LOITER_UNLIM`` at the slot: hold there.

Heading (:class:`Heading`): ``hold`` (the default) leaves every yaw NaN, "keep the
heading", as QGroundControl writes it; ``target`` points the bearing sensor's boresight
at the plan's target estimate (yaw = azimuth from the slot to the target − the
boresight's angle from the nose); ``fixed`` flies a given yaw. The yaw goes into param4
of items 2 and 3 where the autopilot flies it (PX4); ArduPilot keeps no param4 on those
items, so for it a fourth item, ``MAV_CMD_CONDITION_YAW`` (absolute), follows the loiter
and runs when the loiter begins.

Altitude frames:

- ``"relative"``: ``MAV_FRAME_GLOBAL_RELATIVE_ALT_INT``, ``z = alt_amsl − home_amsl``;
- ``"amsl"``: ``MAV_FRAME_GLOBAL_INT``, ``z = alt_amsl``.

The slot comes from a plan (:class:`planner.plan.document.PlanUav`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pymap3d
from pymavlink import mavutil

from links.mavlink.autopilots import Autopilot, keeps_nav_yaw
from links.mavlink.items import MissionItem, canonical_frame, deg_to_e7
from links.mavlink.link import GlobalPosition, HomePosition, valid_position
from planner.core.frames import GeodeticOrigin
from planner.errors import PlannerError, ScenarioError
from planner.plan.document import PlanUav

_M = mavutil.mavlink

AltitudeFrame = Literal["relative", "amsl"]
ALTITUDE_FRAMES: dict[str, int] = {
    "relative": _M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    "amsl": _M.MAV_FRAME_GLOBAL_INT,
}
ON_GROUND_BELOW_M = 1.0
"""Below this height above home a vehicle counts as on the ground (takeoff first)."""


class MissionBuildError(PlannerError, ValueError):
    """A mission cannot be built (e.g. the vehicle reported no valid position)."""


HEADING_MODES = ("hold", "target", "fixed")


@dataclass(frozen=True, slots=True)
class Heading:
    """Which way the UAV faces at its slot.

    Attributes:
        mode: ``"hold"`` (keep whatever heading: yaw NaN), ``"target"`` (the bearing
            sensor's boresight at the target estimate), ``"fixed"`` (``yaw_deg``).
        yaw_deg: the fixed yaw, degrees clockwise from true north.
        boresight_deg: the sensor's boresight, degrees clockwise from the nose.
    """

    mode: str = "hold"
    yaw_deg: float = 0.0
    boresight_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in HEADING_MODES:
            raise ScenarioError(
                "heading", f"{self.mode!r} is not one of {', '.join(HEADING_MODES)}"
            )
        for name in ("yaw_deg", "boresight_deg"):
            if not math.isfinite(getattr(self, name)):
                raise ScenarioError(name, f"must be a finite angle, got {getattr(self, name)}")

    @classmethod
    def parse(cls, text: str, boresight_deg: float = 0.0) -> Heading:
        """``"hold"``, ``"target"``, or a yaw in degrees (``"270"``: fixed)."""
        word = text.strip().lower()
        if word in ("hold", "target"):
            return cls(word, boresight_deg=boresight_deg)
        try:
            yaw = float(word)
        except ValueError:
            raise ScenarioError(
                "heading", f"{text!r} is neither hold, target nor a yaw in degrees"
            ) from None
        return cls("fixed", yaw % 360.0 if math.isfinite(yaw) else yaw, boresight_deg)

    def yaw_at(self, slot: PlanUav, target: tuple[float, float, float] | None) -> float:
        """The yaw at ``slot`` (degrees in [0, 360), NaN for ``hold``); ``target`` is the
        target estimate (lat_deg, lon_deg, alt_m AMSL), needed by ``"target"``.

        Raises:
            MissionBuildError: ``"target"`` without a target.
        """
        if self.mode == "hold":
            return math.nan
        if self.mode == "fixed":
            return self.yaw_deg % 360.0
        if target is None:
            raise MissionBuildError("heading 'target' needs the plan's target (target_enu_m)")
        az, _el, _r = pymap3d.geodetic2aer(*target, slot.lat_deg, slot.lon_deg, slot.alt_m)
        return (float(az) - self.boresight_deg) % 360.0


HOLD = Heading()
"""Keep the heading (yaw NaN everywhere): the default."""


def target_geodetic(
    target_enu_m: Sequence[float] | None, origin: GeodeticOrigin
) -> tuple[float, float, float] | None:
    """A plan's target estimate (ENU metres about ``origin``) as (lat_deg, lon_deg, alt_m)."""
    if target_enu_m is None:
        return None
    lat, lon, alt = pymap3d.enu2geodetic(
        *target_enu_m, origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return float(lat), float(lon), float(alt)


# ---------------------------------------------------------------------------------------
# Altitude frames and geodesy
# ---------------------------------------------------------------------------------------


def resolve_altitude_frame(choice: str, autopilot: Autopilot) -> str:
    """``"auto"`` → ``"amsl"`` for PX4 (it resets home when it arms, so a relative
    mission would fly high by the difference), ``"relative"`` otherwise; any other
    choice as it is."""
    if choice != "auto":
        return choice
    return "amsl" if autopilot is Autopilot.PX4 else "relative"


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
    heading: Heading = HOLD,
    target: tuple[float, float, float] | None = None,
    autopilot: Autopilot = Autopilot.GENERIC,
) -> tuple[MissionItem, ...]:
    """The mission of ``uav`` (see the module docstring).

    Args:
        uav: the slot (``lat_deg``, ``lon_deg``, ``alt_m`` AMSL are used).
        position: the vehicle's current position (never (0, 0)).
        home: the vehicle's home (its AMSL altitude is the reference of ``"relative"``).
        altitude_frame: ``"relative"`` or ``"amsl"``.
        takeoff: first item is NAV_TAKEOFF (True) or NAV_WAYPOINT (False); None decides
            from ``position.relative_alt_m < ON_GROUND_BELOW_M``.
        loiter_radius_m: NAV_LOITER_UNLIM radius (param3); 0 lets the autopilot choose.
        heading: hold, face the target, or a fixed yaw.
        target: the target estimate (lat_deg, lon_deg, alt_m AMSL), for ``heading``.
        autopilot: where the yaw goes (param4, or ArduPilot's CONDITION_YAW item).

    Raises:
        MissionBuildError: invalid position or home; ``"target"`` heading without target.
    """
    frame = mav_frame(altitude_frame)
    z = _slot_z(uav, position, home, frame)
    if takeoff is None:
        takeoff = position.relative_alt_m < ON_GROUND_BELOW_M
    yaw = heading.yaw_at(uav, target)
    in_param4 = keeps_nav_yaw(autopilot)
    slot_yaw = yaw if in_param4 else math.nan
    climb_cmd = _M.MAV_CMD_NAV_TAKEOFF if takeoff else _M.MAV_CMD_NAV_WAYPOINT
    here_x, here_y = deg_to_e7(position.lat_deg), deg_to_e7(position.lon_deg)
    slot_x, slot_y = deg_to_e7(uav.lat_deg), deg_to_e7(uav.lon_deg)
    items = [
        MissionItem(0, frame, climb_cmd, current=1, param4=math.nan, x=here_x, y=here_y, z=z),
        MissionItem(1, frame, _M.MAV_CMD_NAV_WAYPOINT, param4=slot_yaw, x=slot_x, y=slot_y, z=z),
        MissionItem(
            2,
            frame,
            _M.MAV_CMD_NAV_LOITER_UNLIM,
            param3=loiter_radius_m,
            param4=slot_yaw,
            x=slot_x,
            y=slot_y,
            z=z,
        ),
    ]
    if not math.isnan(yaw) and not in_param4:
        items.append(condition_yaw(3, yaw))
    return tuple(items)


def _slot_z(uav: PlanUav, position: GlobalPosition, home: HomePosition, frame: int) -> float:
    """The layer altitude as ``frame``'s z, once position and home are checked.

    Raises:
        MissionBuildError: invalid position or home, a relative altitude not above home.
    """
    if not valid_position(position.lat_deg, position.lon_deg):
        raise MissionBuildError(
            f"vehicle position ({position.lat_deg}, {position.lon_deg}) is not valid; "
            "refusing to build waypoints from it"
        )
    if not valid_position(home.lat_deg, home.lon_deg) or not math.isfinite(home.alt_amsl_m):
        raise MissionBuildError(f"vehicle home {home} is not valid")
    z = altitude_to_frame(uav.alt_m, frame, home.alt_amsl_m)
    if canonical_frame(frame) == _M.MAV_FRAME_GLOBAL_RELATIVE_ALT and z <= 0:
        raise MissionBuildError(
            f"UAV {uav.id}: layer altitude {uav.alt_m:.1f} m AMSL is not above home "
            f"({home.alt_amsl_m:.1f} m AMSL)"
        )
    return z


def condition_yaw(seq: int, yaw_deg: float) -> MissionItem:
    """``MAV_CMD_CONDITION_YAW`` to an absolute ``yaw_deg`` (shortest turn, default rate)."""
    return MissionItem(seq, _M.MAV_FRAME_MISSION, _M.MAV_CMD_CONDITION_YAW, param1=yaw_deg % 360.0)


def expected_mission(
    uav: PlanUav,
    read_back: Sequence[MissionItem],
    home: HomePosition,
    **options: object,
) -> tuple[MissionItem, ...]:
    """The mission the plan prescribes for ``uav``, climbing where ``read_back``'s first
    item climbs (the vehicle's position when it was uploaded), for comparing a mission
    already on the vehicle with the plan: ``build_mission`` with that position and
    takeoff choice, and the other ``options`` as given.

    Raises:
        MissionBuildError: ``read_back`` is empty or starts at no valid position.
    """
    if not read_back:
        raise MissionBuildError("the vehicle holds no mission")
    first = read_back[0]
    here = GlobalPosition(first.lat_deg, first.lon_deg, math.nan, math.nan)
    takeoff = first.command == _M.MAV_CMD_NAV_TAKEOFF
    return build_mission(uav, here, home, takeoff=takeoff, **options)  # type: ignore[arg-type]
