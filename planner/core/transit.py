"""Where each UAV goes: separation of a set of slots, the minimum-transit assignment of
UAVs to slots, the rotation of a ring that minimises it (a grid of assignments, or in
angular order for a large layer), and the paper objective's closed-form optimum."""

from __future__ import annotations

import math

import numpy as np

from planner.core.assignment import batch_assignment, linear_sum_assignment
from planner.core.brent import bounded_minimum
from planner.core.formation import Formation, layer_slots, ring_step, wrap_angle
from planner.errors import GeometryError


def min_separation(positions_enu: np.ndarray) -> tuple[float, int, int]:
    """Smallest pairwise distance and the rows of that pair."""
    p = np.atleast_2d(positions_enu)
    if len(p) < 2:
        return math.inf, 0, 0
    diff = p[:, None, :] - p[None, :, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    np.fill_diagonal(dist, np.inf)
    i, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
    return float(dist[i, j]), int(min(i, j)), int(max(i, j))


def check_separation(positions_enu: np.ndarray, ids: tuple[int, ...], min_sep_m: float) -> None:
    """Raise :class:`GeometryError` naming the pair if two UAVs are closer than ``min_sep_m``."""
    d, i, j = min_separation(positions_enu)
    if d < min_sep_m:
        raise GeometryError(
            f"UAVs {ids[i]} and {ids[j]} would be {d:.3f} m apart, below the minimum "
            f"separation {min_sep_m:.3f} m"
        )


def assign_slots(slots_enu: np.ndarray, current_enu: np.ndarray) -> tuple[np.ndarray, float]:
    """Exact minimum-transit assignment: ``perm[i]`` is the slot of UAV i; returns (perm, total m).

    Minimises Σ_i |slot_perm[i] − p_i| (:mod:`planner.core.assignment`).
    """
    s = np.atleast_2d(slots_enu)
    c = np.atleast_2d(current_enu)
    cost = np.linalg.norm(c[:, None, :] - s[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(cost)
    perm = np.empty(len(c), dtype=int)
    perm[rows] = cols
    return perm, float(cost[rows, cols].sum())


def _grid_costs(
    formation: Formation, q: int, rho_m: float, current: np.ndarray, angles: np.ndarray
) -> np.ndarray:
    """The minimum-transit cost of layer q at every rotation of ``angles`` ``(G,)``: the
    slots of every rotation at once, one assignment problem per rotation."""
    layer = formation.layers[q]
    step = ring_step(rho_m, formation.baseline_m) if layer.size > 1 else 0.0
    a = angles[:, None] + step * np.arange(layer.size)[None, :]
    e1, e2, n = formation.basis.T
    centre = formation.target_enu_m + layer.offset_m * n
    slots = centre + rho_m * (np.cos(a)[..., None] * e1 + np.sin(a)[..., None] * e2)
    dist = np.linalg.norm(current[None, :, None, :] - slots[:, None, :, :], axis=3)
    rows, cols = batch_assignment(dist)
    out = np.empty(len(angles))
    for g, c in enumerate(dist):
        out[g] = c[rows[g], cols[g]].sum()
    return out


def min_transit_rotation(
    formation: Formation, q: int, rho_m: float, current_enu: np.ndarray, *, grid: int = 720
) -> float:
    """Rotation φ_q of layer q minimising the minimum-transit assignment of its UAVs.

    The cost is piecewise smooth in φ: a grid of ``grid`` angles, then a bounded
    refinement around the best one. ``current_enu`` are the layer's UAV positions ``(n_q, 3)``.
    """

    def cost(phi: float) -> float:
        return assign_slots(layer_slots(formation, q, rho_m, phi), current_enu)[1]

    angles = np.linspace(-math.pi, math.pi, grid, endpoint=False)
    costs = _grid_costs(formation, q, rho_m, np.atleast_2d(current_enu), angles)
    best = float(angles[int(np.argmin(costs))])
    width = 2.0 * math.pi / grid
    x, fun = bounded_minimum(cost, best - width, best + width, xatol=1e-10)
    phi = x if fun <= costs.min() else best
    return float(wrap_angle(phi))


def order_slots_for_uavs(
    formation: Formation, x: np.ndarray, current_by_id: dict[int, np.ndarray]
) -> dict[int, np.ndarray]:
    """Position of each UAV id for x: slots of each layer given by minimum-transit assignment."""
    out: dict[int, np.ndarray] = {}
    for q, layer in enumerate(formation.layers):
        slots = layer_slots(formation, q, x[2 * q], x[2 * q + 1])
        current = np.array([current_by_id[i] for i in layer.uav_ids])
        perm, _ = assign_slots(slots, current)
        for k, uid in enumerate(layer.uav_ids):
            out[uid] = slots[perm[k]]
    return out


def paper_optimum(formation: Formation, current_by_id: dict[int, np.ndarray]) -> np.ndarray:
    """Closed-form optimum of the ``paper`` objective: every ring at ρ_lo,q.

    The paper objective does not fix the rotations; each is set to the minimum-transit
    rotation of the layer's UAVs from their current positions.
    """
    x = np.empty(formation.dim)
    for q, layer in enumerate(formation.layers):
        rho = layer.rho_lo_m
        current = np.array([current_by_id[i] for i in layer.uav_ids])
        x[2 * q] = rho
        x[2 * q + 1] = min_transit_rotation(formation, q, rho, current)
    return x


LARGE_LAYER = 64
"""Above this many UAVs a layer's initial rotation is matched in angular order
(:func:`cyclic_rotation`): a grid of assignment problems of a thousand UAVs takes minutes."""


def cyclic_rotation(formation: Formation, q: int, rho_m: float, current: np.ndarray) -> float:
    """The rotation of a large layer whose slots, matched to the UAVs in angular order
    (UAV m of the sorted azimuths to slot (m + s) mod n), are closest in total: every
    shift s with its best rotation (the circular mean of the offsets), then a bounded
    refinement of the best one. O(n²) instead of a grid of assignment problems."""
    layer = formation.layers[q]
    e1, e2, axis = formation.basis.T
    d = current - (formation.target_enu_m + layer.offset_m * axis)
    theta = np.sort(np.arctan2(d @ e2, d @ e1))
    pos = current[np.argsort(np.arctan2(d @ e2, d @ e1))]
    n = len(theta)
    step = ring_step(rho_m, formation.baseline_m) if n > 1 else 0.0
    slot_k = (np.arange(n)[None, :] + np.arange(n)[:, None]) % n  # (shift, m)
    off = theta[None, :] - slot_k * step
    phi = np.arctan2(np.sin(off).sum(axis=1), np.cos(off).sum(axis=1))  # (shift,)

    def cost(p: float, k: np.ndarray) -> float:
        a = p + k * step
        slots = formation.target_enu_m + layer.offset_m * axis
        slots = slots + rho_m * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)
        return float(np.sum(np.linalg.norm(slots - pos, axis=1)))

    costs = [cost(float(phi[s]), slot_k[s]) for s in range(n)]
    best = int(np.argmin(costs))
    x, fun = bounded_minimum(
        lambda p: cost(p, slot_k[best]),
        phi[best] - step / 2,
        phi[best] + step / 2,
        xatol=1e-10,
    )
    out = x if fun <= costs[best] else float(phi[best])
    return float(wrap_angle(out))
