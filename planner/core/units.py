"""The optimal observation unit of the paper (§3): a sensor's two optimal neighbours.

Given S_i, the target T, the baseline l and the layer basis, the optimal neighbour S_j
lies in S_i's layer at distance l from it with |S_j T| = |S_i T| (an isosceles triangle).
A chain of such units is what puts a layer's UAVs on one ring (:mod:`planner.core.formation`).
"""

from __future__ import annotations

import math

import numpy as np

from planner.errors import GeometryError


def optimal_neighbours(
    sensor_enu: np.ndarray, target_enu: np.ndarray, baseline_m: float, basis: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The two optimal neighbours {S_j, S'_j} of S_i (paper §3).

    In S_i's observation-plane frame (X2 toward T's projection, Z2 = n) the target's
    projection is at (ρ_i, 0); S_j lies in the layer plane with |S_j| = l and
    |S_j − T| = |S_i − T|, hence x_j = l² / (2 ρ_i), y_j = ±sqrt(l² − x_j²), z_j = 0.
    The two points are returned in ENU (y_j > 0 first). Raises :class:`GeometryError` when
    l > 2ρ_i (no such point).
    """
    s = np.asarray(sensor_enu, float)
    t = np.asarray(target_enu, float)
    d = basis.T @ (t - s)
    rho = float(np.hypot(d[0], d[1]))
    if baseline_m > 2.0 * rho:
        raise GeometryError(
            f"no optimal neighbour: baseline {baseline_m:.3f} m exceeds twice the sensor's "
            f"distance from the target axis (2ρ = {2 * rho:.3f} m)"
        )
    azimuth = math.atan2(d[1], d[0])
    x_j = baseline_m**2 / (2.0 * rho)
    y_j = math.sqrt(max(0.0, baseline_m**2 - x_j**2))
    frame = basis @ np.array(
        [
            [math.cos(azimuth), -math.sin(azimuth), 0.0],
            [math.sin(azimuth), math.cos(azimuth), 0.0],
            [0.0, 0.0, 1.0],
        ]
    )
    return s + frame @ np.array([x_j, y_j, 0.0]), s + frame @ np.array([x_j, -y_j, 0.0])
