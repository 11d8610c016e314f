"""The mock's motion: straight towards a target at set speeds, on the WGS84 ellipsoid.

Positions are geodetic (degrees, metres; the mock treats its heights as AMSL, as the
rest of the project does). Each step looks at the target in the local ENU frame of the
current position (``pymap3d.geodetic2enu``), moves at most ``speed_h_mps · dt``
horizontally and ``speed_v_mps · dt`` vertically along that direction and converts back
(``pymap3d.enu2geodetic``), so no flat-earth approximation is involved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d

from links.mavlink.codec import dialect
from links.mavlink.items import MissionItem, canonical_frame

_M = dialect


@dataclass(frozen=True, slots=True)
class Geodetic:
    """A position: WGS84 latitude and longitude in degrees, altitude in metres AMSL."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


def offset(origin: Geodetic, enu_m: tuple[float, float, float]) -> Geodetic:
    """The point ``enu_m`` (east, north, up; metres) from ``origin`` in its ENU frame."""
    if enu_m == (0.0, 0.0, 0.0):
        return origin
    lat, lon, alt = pymap3d.enu2geodetic(*enu_m, origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
    return Geodetic(float(lat), float(lon), float(alt))


def step_towards(
    here: Geodetic, target: Geodetic, *, speed_h_mps: float, speed_v_mps: float, dt_s: float
) -> tuple[Geodetic, float]:
    """One step of straight flight from ``here`` towards ``target`` lasting ``dt_s`` s.

    Returns:
        the new position (``target`` itself once both steps reach it) and the distance
        still to go, ``hypot(horizontal left, vertical left)``, metres.
    """
    east, north, up = (
        float(v)
        for v in pymap3d.geodetic2enu(
            target.lat_deg,
            target.lon_deg,
            target.alt_amsl_m,
            here.lat_deg,
            here.lon_deg,
            here.alt_amsl_m,
        )
    )
    horiz = math.hypot(east, north)
    step_h = min(horiz, speed_h_mps * max(0.0, dt_s))
    step_v = min(abs(up), speed_v_mps * max(0.0, dt_s))
    left = math.hypot(horiz - step_h, abs(up) - step_v)
    if step_h == horiz and step_v == abs(up):
        return target, 0.0
    scale = step_h / horiz if horiz > 0 else 0.0
    moved = offset(here, (east * scale, north * scale, math.copysign(step_v, up)))
    return moved, left


def item_target(item: MissionItem, here: Geodetic, home_alt_amsl_m: float) -> Geodetic:
    """Where ``item`` sends the vehicle: its position (``here``'s when it gives 0, 0) at
    its altitude, relative to home in ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (and its INT
    twin), AMSL otherwise."""
    lat, lon = item.lat_deg, item.lon_deg
    if item.x == 0 and item.y == 0:
        lat, lon = here.lat_deg, here.lon_deg
    relative = canonical_frame(item.frame) == _M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    return Geodetic(lat, lon, item.z + (home_alt_amsl_m if relative else 0.0))
