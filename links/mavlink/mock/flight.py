"""The mock's motion: straight towards the current item at set speeds.

The position is kept as east, north, up metres in the ENU frame about home, where a
step is plain vector arithmetic; pymap3d (WGS-84) converts an item's target into that
frame once per item and the position back to latitude, longitude and altitude only when
it is read. No flat-earth approximation is involved: items are reached exactly, and the
path between them is a straight line in space (a level leg in the frame rises above the
ellipsoid by d²/2R with the distance d from home: 8 cm at 1 km).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d

from links.mavlink.codec import dialect
from links.mavlink.items import MissionItem, canonical_frame

_M = dialect

Enu = tuple[float, float, float]
"""East, north, up, metres."""


@dataclass(frozen=True, slots=True)
class Geodetic:
    """A position: WGS84 latitude and longitude in degrees, altitude in metres AMSL."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


def to_enu(point: Geodetic, origin: Geodetic) -> Enu:
    """``point`` in the ENU frame about ``origin``, metres (``pymap3d.geodetic2enu``)."""
    enu = pymap3d.geodetic2enu(
        point.lat_deg,
        point.lon_deg,
        point.alt_amsl_m,
        origin.lat_deg,
        origin.lon_deg,
        origin.alt_amsl_m,
    )
    return float(enu[0]), float(enu[1]), float(enu[2])


def to_geodetic(enu_m: Enu, origin: Geodetic) -> Geodetic:
    """The point ``enu_m`` about ``origin`` (``pymap3d.enu2geodetic``)."""
    if enu_m == (0.0, 0.0, 0.0):
        return origin
    lat, lon, alt = pymap3d.enu2geodetic(*enu_m, origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
    return Geodetic(float(lat), float(lon), float(alt))


def step_towards(
    here_m: Enu, target_m: Enu, *, speed_h_mps: float, speed_v_mps: float, dt_s: float
) -> tuple[Enu, float]:
    """One step of ``dt_s`` s from ``here_m`` towards ``target_m`` (one ENU frame): at
    most ``speed_h_mps · dt_s`` horizontally and ``speed_v_mps · dt_s`` vertically.

    Returns:
        the new position (``target_m`` itself once both steps reach it) and the distance
        still to go, ``hypot(horizontal left, vertical left)``, metres.
    """
    east, north, up = (t - h for t, h in zip(target_m, here_m, strict=True))
    horiz = math.hypot(east, north)
    step_h = min(horiz, speed_h_mps * max(0.0, dt_s))
    step_v = min(abs(up), speed_v_mps * max(0.0, dt_s))
    if step_h == horiz and step_v == abs(up):
        return target_m, 0.0
    scale = step_h / horiz if horiz > 0 else 0.0
    moved = (
        here_m[0] + east * scale,
        here_m[1] + north * scale,
        here_m[2] + math.copysign(step_v, up),
    )
    return moved, math.hypot(horiz - step_h, abs(up) - step_v)


def item_target(item: MissionItem, here: Geodetic, home: Geodetic) -> Geodetic:
    """Where ``item`` sends the vehicle: its position (``here``'s when it gives 0, 0) at
    its altitude, relative to home in ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (and its INT
    twin), AMSL otherwise."""
    lat, lon = item.lat_deg, item.lon_deg
    if item.x == 0 and item.y == 0:
        lat, lon = here.lat_deg, here.lon_deg
    relative = canonical_frame(item.frame) == _M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    return Geodetic(lat, lon, item.z + (home.alt_amsl_m if relative else 0.0))


class Flight:
    """Where the mock is, and its motion towards one item after another.

    Args:
        home: the origin of the ENU frame.
        start_enu_m: the first position, metres about home.
    """

    def __init__(self, home: Geodetic, start_enu_m: Enu) -> None:
        self.home = home
        self.enu_m: Enu = (float(start_enu_m[0]), float(start_enu_m[1]), float(start_enu_m[2]))
        self._here: Geodetic | None = None
        self._target: tuple[tuple[int, MissionItem], Enu] | None = None

    @property
    def here(self) -> Geodetic:
        """The position, geodetic (converted when it changed)."""
        if self._here is None:
            self._here = to_geodetic(self.enu_m, self.home)
        return self._here

    def towards(
        self, seq: int, item: MissionItem, *, speed_h_mps: float, speed_v_mps: float, dt_s: float
    ) -> float:
        """Fly ``dt_s`` s towards item ``seq``; return the distance left, metres."""
        key = (seq, item)
        if self._target is None or self._target[0] != key:
            target = item_target(item, self.here, self.home)
            self._target = (key, to_enu(target, self.home))
        moved, left = step_towards(
            self.enu_m, self._target[1], speed_h_mps=speed_h_mps, speed_v_mps=speed_v_mps, dt_s=dt_s
        )
        if moved != self.enu_m:
            self.enu_m, self._here = moved, None
        return left
