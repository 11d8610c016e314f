"""Reference frames: local ENU about a geodetic origin, the layer basis, and each
sensor's line-of-sight (LOS) and observation-plane frames.

Conventions (all angles in radians, all lengths in metres):

- Inertial frame: local East-North-Up about a WGS-84 origin; the conversion to and from
  geodetic coordinates is pymap3d's (``enu2geodetic`` / ``geodetic2enu``). Heights are
  taken in the same datum as the origin's ``alt_m`` (the project uses metres above mean
  sea level; see ``docs/frames.md``).
- Layer basis ``(e1, e2, n)``: ``n`` is the unit normal of the altitude layers (Up for
  real missions; the paper's experiments stack along East), ``e1``/``e2`` span the layer
  plane and ``e1 × e2 = n``. Azimuth is measured in the layer plane from ``e1`` toward
  ``e2``; elevation is the angle above the layer plane.
- Frame matrices are 3×3 with the frame's axes as *columns*, expressed in ENU, so
  ``v_enu = C @ v_frame`` and ``v_frame = C.T @ v_enu``.
- Observation-plane frame of sensor S (paper's O2X2Y2Z2): origin S, X2 the projection of
  S→T on the layer plane, Z2 = n, Y2 = Z2 × X2.
- LOS frame of S (paper's O1X1Y1Z1): X1 along S→T, Y1 = Y2, Z1 = X1 × Y1. It is the
  observation-plane frame turned about Y2 by the sight elevation q_θ:
  ``C_los = C_obs @ rot_y(-q_θ)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

from planner.errors import GeometryError

_AXIS_NAMES = {
    "up": (0.0, 0.0, 1.0),
    "east": (1.0, 0.0, 0.0),
    "north": (0.0, 1.0, 0.0),
}


@dataclass(frozen=True)
class GeodeticOrigin:
    """Mission origin: WGS-84 latitude/longitude in degrees, altitude in metres."""

    lat_deg: float
    lon_deg: float
    alt_m: float


def enu_to_geodetic(
    enu_m: np.ndarray, origin: GeodeticOrigin
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ENU positions ``(..., 3)`` in metres → ``(lat_deg, lon_deg, alt_m)`` arrays ``(...)``."""
    enu = np.asarray(enu_m, dtype=float)
    lat, lon, alt = pymap3d.enu2geodetic(
        enu[..., 0], enu[..., 1], enu[..., 2], origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return np.asarray(lat), np.asarray(lon), np.asarray(alt)


def geodetic_to_enu(
    lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray, origin: GeodeticOrigin
) -> np.ndarray:
    """Geodetic ``(lat_deg, lon_deg, alt_m)`` arrays ``(...)`` → ENU ``(..., 3)`` in metres."""
    e, n, u = pymap3d.geodetic2enu(
        lat_deg, lon_deg, alt_m, origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return np.stack([np.asarray(e), np.asarray(n), np.asarray(u)], axis=-1)


def axis_vector(axis: str | tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """The unit layer axis from a name (``up``, ``east``, ``north``) or a 3-vector."""
    if isinstance(axis, str):
        try:
            v = np.array(_AXIS_NAMES[axis])
        except KeyError:
            raise GeometryError(
                f"unknown layer axis {axis!r}; use up, east, north or a vector"
            ) from None
    else:
        v = np.asarray(axis, dtype=float)
    norm = float(np.linalg.norm(v))
    if v.shape != (3,) or not np.isfinite(norm) or norm < 1e-12:
        raise GeometryError(f"layer axis must be a finite non-zero 3-vector, got {v!r}")
    return v / norm


def layer_basis(axis: str | tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """Right-handed layer basis as a 3×3 matrix with columns ``(e1, e2, n)`` in ENU.

    ``e1`` is the ENU axis cyclically after the axis's dominant component, made
    orthogonal to ``n`` (for ``n = Up``: ``e1 = East``, ``e2 = North``; for ``n = East``:
    ``e1 = North``, ``e2 = Up``).
    """
    n = axis_vector(axis)
    dominant = int(np.argmax(np.abs(n)))
    ref = np.zeros(3)
    ref[(dominant + 1) % 3] = 1.0
    e1 = ref - (ref @ n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    return np.column_stack([e1, e2, n])


def rot_z(angle_rad: float) -> np.ndarray:
    """Rotation by ``angle_rad`` about the third axis (active, right-handed)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(angle_rad: float) -> np.ndarray:
    """Rotation by ``angle_rad`` about the second axis (active, right-handed)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def sight_angles(
    sensor_enu: np.ndarray, target_enu: np.ndarray, basis: np.ndarray
) -> tuple[float, float]:
    """Sight azimuth q_φ and elevation q_θ (radians) of ``target`` seen from ``sensor``.

    q_φ = atan2(d·e2, d·e1), q_θ = atan2(d·n, |d projected on the layer plane|), d = T − S.
    """
    d = basis.T @ (np.asarray(target_enu, float) - np.asarray(sensor_enu, float))
    horizontal = float(np.hypot(d[0], d[1]))
    if horizontal < 1e-9 * max(1.0, float(np.linalg.norm(d))):
        raise GeometryError("line of sight is along the layer axis: azimuth undefined")
    return float(np.arctan2(d[1], d[0])), float(np.arctan2(d[2], horizontal))


def obs_from_layer(azimuth_rad: float) -> np.ndarray:
    """Observation-plane axes in layer-basis coordinates: a turn by q_φ about n."""
    return rot_z(azimuth_rad)


def los_from_obs(elevation_rad: float) -> np.ndarray:
    """LOS axes in observation-plane coordinates: a turn by −q_θ about Y2 (X1 tilts up)."""
    return rot_y(-elevation_rad)


def obs_frame(sensor_enu: np.ndarray, target_enu: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Observation-plane frame of ``sensor``: columns (X2, Y2, Z2) in ENU."""
    az, _ = sight_angles(sensor_enu, target_enu, basis)
    return basis @ obs_from_layer(az)


def los_frame(sensor_enu: np.ndarray, target_enu: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """LOS frame of ``sensor``: columns (X1, Y1, Z1) in ENU, X1 the unit line of sight."""
    az, el = sight_angles(sensor_enu, target_enu, basis)
    return basis @ obs_from_layer(az) @ los_from_obs(el)
