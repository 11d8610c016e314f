"""The layered, fixed-baseline formation model.

Layers q = 0..Q are planes normal to the layer axis n at signed offsets h_q from the
target T (``offset_m``: (p − T)·n for any point p of the plane). Inside a layer the
UAVs form a chain of optimal observation units: they sit on one ring about the axis
through T, radius ρ_q, adjacent UAVs a chord l apart, i.e. at angles φ_q + kΔ_q with

    Δ_q = 2 arcsin(l / (2 ρ_q)),        k = 0 .. n_q − 1.

The decision vector is x = (ρ_0, φ_0, ρ_1, φ_1, …) (2(Q+1) entries). The feasible set X
is the box ρ_lo,q ≤ ρ_q ≤ ρ_hi,q with angles wrapped to [−π, π]:

    ρ_lo,q = max( l / (2 sin(π / n_q))  (non-overlap, n_q ≥ 2; l/2 for n_q = 1),
                  sqrt(max(0, s² − h_q²)) (stand-off distance s from the target) )

Its Euclidean projection is exact: clip each radius, wrap each angle.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from planner.core.assignment import linear_sum_assignment
from planner.errors import GeometryError


@dataclass(frozen=True)
class Layer:
    """One altitude layer: its axial offset from the target, its UAVs and its radius bounds."""

    index: int
    offset_m: float
    uav_ids: tuple[int, ...]
    rho_lo_m: float
    rho_hi_m: float

    @property
    def size(self) -> int:
        return len(self.uav_ids)


@dataclass(frozen=True)
class Formation:
    """A planning problem's geometry: target, layer basis columns ``(e1, e2, n)``, l, layers."""

    target_enu_m: np.ndarray
    basis: np.ndarray
    baseline_m: float
    layers: tuple[Layer, ...]

    @property
    def dim(self) -> int:
        """Length of the decision vector x."""
        return 2 * len(self.layers)

    @property
    def uav_ids(self) -> tuple[int, ...]:
        """UAV ids in slot order: layer by layer, in each layer in the order of ``uav_ids``."""
        return tuple(i for layer in self.layers for i in layer.uav_ids)

    def constraint_set(self) -> ConstraintSet:
        return ConstraintSet(
            np.array([layer.rho_lo_m for layer in self.layers]),
            np.array([layer.rho_hi_m for layer in self.layers]),
        )


# --- layers -------------------------------------------------------------------------


def check_layer_offsets(offsets_m: np.ndarray, safe_separation_m: float) -> None:
    """Raise :class:`GeometryError` if two layers are closer than ΔH along the axis."""
    off = np.asarray(offsets_m, float)
    order = np.argsort(off)
    for a, b in itertools.pairwise(order):
        gap = off[b] - off[a]
        if gap < safe_separation_m * (1.0 - 1e-12):
            raise GeometryError(
                f"layers {a} and {b} are {gap:.3f} m apart, less than the safe separation "
                f"ΔH = {safe_separation_m:.3f} m"
            )


TWO_UAV_MARGIN = 1e-9
"""A ring of two UAVs is kept (1 + TWO_UAV_MARGIN) · l/2 wide at least (5e-7 m at l = 1 km):
at exactly l/2 the two UAVs are antipodal, Δ'(ρ) is infinite and the chain rule of the
slot Jacobian turns 0·∞ into rounding noise (a gradient of 1e134, or of the wrong sign),
although the costs are smooth there (:mod:`planner.core.slots`)."""


def nonoverlap_bound(n: int, baseline_m: float) -> float:
    """Smallest ring radius holding ``n`` UAVs a chord l apart: l / (2 sin(π/n)); l/2 for
    n = 1 and (1 + :data:`TWO_UAV_MARGIN`) l/2 for n = 2."""
    if n < 1:
        raise GeometryError("a layer needs at least one UAV")
    if n == 1:
        return baseline_m / 2.0
    if n == 2:
        return (1.0 + TWO_UAV_MARGIN) * baseline_m / 2.0
    return baseline_m / (2.0 * math.sin(math.pi / n))


def standoff_bound(offset_m: float, standoff_m: float) -> float:
    """Smallest ring radius keeping slant range ≥ standoff: sqrt(max(0, s² − h²))."""
    return math.sqrt(max(0.0, standoff_m**2 - offset_m**2))


def axial_offsets(
    positions_enu: np.ndarray, target_enu: np.ndarray, basis: np.ndarray
) -> np.ndarray:
    """Signed axial offsets (p − T)·n of positions ``(N, 3)``."""
    return (np.atleast_2d(positions_enu) - np.asarray(target_enu, float)) @ basis[:, 2]


def assign_layers(
    positions_enu: np.ndarray,
    target_enu: np.ndarray,
    basis: np.ndarray,
    layer_offsets_m: np.ndarray,
    capacities: list[int],
    fixed: dict[int, int] | None = None,
) -> np.ndarray:
    """Layer index for each UAV: exact minimum total climb |h(p_i) − h_q| under capacities.

    ``fixed`` maps UAV row → layer for UAVs whose layer is imposed. Solved as an assignment
    problem (:mod:`planner.core.assignment`) over one column per free place in a layer.
    """
    fixed = dict(fixed or {})
    pos = np.atleast_2d(positions_enu)
    remaining = list(capacities)
    for q in fixed.values():
        remaining[q] -= 1
        if remaining[q] < 0:
            raise GeometryError(f"layer {q} is given more UAVs than its count {capacities[q]}")
    free_rows = [r for r in range(len(pos)) if r not in fixed]
    columns = [q for q, c in enumerate(remaining) for _ in range(c)]
    if len(columns) != len(free_rows):
        raise GeometryError(
            f"layer counts hold {sum(capacities)} UAVs but the formation has {len(pos)}"
        )
    result = np.full(len(pos), -1, dtype=int)
    for row, q in fixed.items():
        result[row] = q
    if free_rows:
        h = axial_offsets(pos[free_rows], target_enu, basis)
        cost = np.abs(h[:, None] - np.asarray(layer_offsets_m, float)[columns][None, :])
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols, strict=True):
            result[free_rows[r]] = columns[c]
    return result


class RingTooSmallError(GeometryError):
    """A layer's ring cannot hold its UAVs inside the largest radius allowed.

    Attributes:
        layer: the layer's index.
        size: its number of UAVs.
        rho_lo_m: the smallest radius that holds them (non-overlap, stand-off).
        rho_hi_m: the largest radius allowed.
    """

    def __init__(self, layer: int, size: int, rho_lo_m: float, rho_hi_m: float) -> None:
        self.layer, self.size, self.rho_lo_m, self.rho_hi_m = layer, size, rho_lo_m, rho_hi_m
        super().__init__(
            f"layer {layer} cannot hold its {size} UAVs: the ring needs ρ ≥ {rho_lo_m:.2f} m "
            f"but the largest radius is {rho_hi_m} m"
        )


@dataclass(frozen=True)
class LayerPlan:
    """What a layer is given: its axial offset, its size, and its UAVs when they are listed."""

    offset_m: float
    count: int
    listed: tuple[int, ...] | None = None


def build_formation(
    target_enu_m: np.ndarray,
    basis: np.ndarray,
    baseline_m: float,
    layers: Sequence[LayerPlan],
    uav_ids: Sequence[int],
    positions_enu_m: np.ndarray,
    fixed: Mapping[int, int],
    *,
    standoff_m: float,
    rho_hi_m: float,
) -> Formation:
    """The formation: UAVs assigned to layers (exact minimum climb), each layer's bounds.

    Args:
        target_enu_m: the target T ``(3,)``.
        basis: the layer basis columns ``(e1, e2, n)``.
        baseline_m: l.
        layers: each layer's offset, size and (optionally) its listed UAVs.
        uav_ids: the UAVs, in the order of ``positions_enu_m`` rows.
        positions_enu_m: their current positions ``(N, 3)``.
        fixed: row → layer for the UAVs whose layer is imposed.
        standoff_m: least slant range to the target.
        rho_hi_m: largest ring radius.

    A layer's UAVs are its listed ones (in that order) or those the assignment gives it
    (in row order). Radius bounds: ρ_lo,q = max(non-overlap, stand-off), ρ_hi = ``rho_hi_m``.

    Raises:
        GeometryError: the layer counts cannot be met.
        RingTooSmallError: a layer's ring would have to be larger than ``rho_hi_m``.
    """
    assignment = assign_layers(
        positions_enu_m,
        target_enu_m,
        basis,
        [lp.offset_m for lp in layers],
        [lp.count for lp in layers],
        dict(fixed),
    )
    out = []
    for q, lp in enumerate(layers):
        ids = tuple(uid for row, uid in enumerate(uav_ids) if assignment[row] == q)
        if lp.listed:
            ids = tuple(lp.listed)
        rho_lo = max(
            nonoverlap_bound(len(ids), baseline_m), standoff_bound(lp.offset_m, standoff_m)
        )
        if rho_lo > rho_hi_m:
            raise RingTooSmallError(q, len(ids), rho_lo, rho_hi_m)
        out.append(Layer(q, lp.offset_m, ids, rho_lo, rho_hi_m))
    return Formation(np.asarray(target_enu_m, float), basis, baseline_m, tuple(out))


# --- rings and slots -------------------------------------------------------------------


def ring_step(rho_m: float, baseline_m: float) -> float:
    """Angular step Δ = 2 arcsin(l / (2ρ)) between adjacent UAVs on a ring of radius ρ."""
    ratio = baseline_m / (2.0 * rho_m)
    if not 0.0 < ratio <= 1.0 + 1e-12:
        raise GeometryError(f"ring radius {rho_m:.3f} m is below l/2 = {baseline_m / 2:.3f} m")
    return 2.0 * math.asin(min(1.0, ratio))


def layer_slots(formation: Formation, q: int, rho_m: float, phi_rad: float) -> np.ndarray:
    """Slots ``(n_q, 3)`` of layer q: T + h_q n + ρ (cos a_k e1 + sin a_k e2), a_k = φ + kΔ."""
    layer = formation.layers[q]
    step = ring_step(rho_m, formation.baseline_m) if layer.size > 1 else 0.0
    a = phi_rad + step * np.arange(layer.size)
    e1, e2, n = formation.basis.T
    centre = formation.target_enu_m + layer.offset_m * n
    return centre + rho_m * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)


def slot_positions(x: np.ndarray, formation: Formation) -> np.ndarray:
    """All slot positions ``(N, 3)`` for decision vector x, layer by layer (see ``uav_ids``)."""
    x = np.asarray(x, float)
    return np.vstack(
        [layer_slots(formation, q, x[2 * q], x[2 * q + 1]) for q in range(len(formation.layers))]
    )


def unit_pairs(formation: Formation) -> list[tuple[int, int]]:
    """Row pairs (into :func:`slot_positions`) of the in-layer units (adjacent slots)."""
    pairs: list[tuple[int, int]] = []
    start = 0
    for layer in formation.layers:
        pairs.extend((start + k, start + k + 1) for k in range(layer.size - 1))
        start += layer.size
    return pairs


# --- constraint set -----------------------------------------------------------------------


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles to [−π, π]: a − 2π·rint(a / 2π), elementwise (vectorised; an angle in
    [−π, π] is returned unchanged, so wrapping twice changes nothing)."""
    a = np.asarray(a, float)
    out = a - _TWO_PI * np.rint(a / _TWO_PI)
    if np.any(np.abs(out) > _WRAPPED):  # |a| ≳ 2⁵³: rint(a/2π)·2π is no longer exact
        out = np.where(np.abs(out) > _WRAPPED, np.remainder(a + math.pi, _TWO_PI) - math.pi, out)
    return out


_TWO_PI = 2.0 * math.pi
_WRAPPED = math.pi * (1.0 + 1e-12)


@dataclass(frozen=True)
class ConstraintSet:
    """X: ρ_q ∈ [rho_lo[q], rho_hi[q]], φ_q wrapped; exact Euclidean projection."""

    rho_lo: np.ndarray
    rho_hi: np.ndarray

    def project(self, x: np.ndarray) -> np.ndarray:
        """Ω_X(x): clip the radii to their bounds, wrap the rotations to [−π, π]
        (the one projection of the project); x ``(n,)`` or a stack of rows ``(M, n)``."""
        out = self.clip_radii(x)
        out[..., 1::2] = wrap_angle(out[..., 1::2])
        return out

    def clip_radii(self, x: np.ndarray) -> np.ndarray:
        """x with its radii clipped to [ρ_lo, ρ_hi] and its rotations as they are (a copy)."""
        out = np.array(x, float)
        out[..., 0::2] = np.minimum(np.maximum(out[..., 0::2], self.rho_lo), self.rho_hi)
        return out

    def contains(self, x: np.ndarray) -> bool:
        x = np.asarray(x, float)
        rho, phi = x[0::2], x[1::2]
        return bool(
            np.all(rho >= self.rho_lo)
            and np.all(rho <= self.rho_hi)
            and np.all(np.abs(phi) <= math.pi)
        )


# The minimum-transit half of the model lives in :mod:`planner.core.transit`; its names
# stay importable from here.
from planner.core.transit import (  # noqa: E402
    assign_slots,
    check_separation,
    min_separation,
    min_transit_rotation,
    order_slots_for_uavs,
    paper_optimum,
)

__all__ = [
    "TWO_UAV_MARGIN",
    "ConstraintSet",
    "Formation",
    "Layer",
    "LayerPlan",
    "RingTooSmallError",
    "assign_layers",
    "assign_slots",
    "axial_offsets",
    "build_formation",
    "check_layer_offsets",
    "check_separation",
    "layer_slots",
    "min_separation",
    "min_transit_rotation",
    "nonoverlap_bound",
    "order_slots_for_uavs",
    "paper_optimum",
    "ring_step",
    "slot_positions",
    "standoff_bound",
    "unit_pairs",
    "wrap_angle",
]
