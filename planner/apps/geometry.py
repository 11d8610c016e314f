"""What the pictures and the web page draw beside the slots: the target's error ellipse,
the layer rings, each UAV's start and transit path, heights above the origin.

All in ENU metres about the plan's origin; the page converts to degrees with
:func:`planner.core.frames.enu_to_geodetic`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from planner.core.frames import axis_vector, layer_basis
from planner.core.gdop import fisher_information
from planner.plan.document import Plan


def axis_of(plan: Plan) -> np.ndarray:
    """The plan's unit layer normal (ENU); ``up`` when the plan does not say."""
    return axis_vector(plan.layer_axis if plan.layer_axis is not None else "up")


def basis_of(plan: Plan) -> np.ndarray:
    """The plan's layer basis: columns e1, e2 in the layer plane and the normal."""
    return layer_basis(plan.layer_axis if plan.layer_axis is not None else "up")


def slots_enu(plan: Plan) -> np.ndarray:
    """The slots ``(N, 3)`` in the order of ``plan.uavs`` (metres, ENU)."""
    return np.array([u.enu_m for u in plan.uavs], float)


def covariance(plan: Plan) -> np.ndarray | None:
    """The CRLB covariance F⁻¹ (``(3, 3)``, m²) of the target estimate from the plan's slots;
    None when the plan has no target or the target is unobservable (F singular)."""
    if plan.target_enu_m is None:
        return None
    sigma = np.array([u.sigma_rad for u in plan.uavs])
    info = fisher_information(
        slots_enu(plan),
        np.array(plan.target_enu_m),
        sigma,
        plan.error_model or "isotropic",
        axis_of(plan),
    )
    eig = np.linalg.eigvalsh(0.5 * (info + info.T))
    if eig[0] <= eig[-1] * 1e-14 or eig[0] <= 0.0:
        return None
    return np.linalg.inv(info)


@dataclass(frozen=True)
class Ellipse:
    """The 1-σ error ellipse of the target estimate in the East–North plane.

    ``semi_major_m``/``semi_minor_m`` are the square roots of the eigenvalues of the
    horizontal block of F⁻¹; ``angle_rad`` is the major axis' direction from East,
    counter-clockwise. ``rms_3d_m`` = sqrt(trace F⁻¹) is the network GDOP.
    """

    semi_major_m: float
    semi_minor_m: float
    angle_rad: float
    rms_3d_m: float

    def points_en(self, centre_en: np.ndarray, n: int = 73) -> np.ndarray:
        """``(n, 2)`` East/North points on the ellipse about ``centre_en`` (closed)."""
        t = np.linspace(0.0, 2.0 * np.pi, n)
        c, s = np.cos(self.angle_rad), np.sin(self.angle_rad)
        x, y = self.semi_major_m * np.cos(t), self.semi_minor_m * np.sin(t)
        return np.asarray(centre_en)[:2] + np.stack([c * x - s * y, s * x + c * y], axis=1)


def error_ellipse(plan: Plan) -> Ellipse | None:
    """The plan's horizontal 1-σ error ellipse (see :class:`Ellipse`), or None."""
    p = covariance(plan)
    return None if p is None else ellipse_of(p)


def ellipse_of(p: np.ndarray) -> Ellipse:
    """The horizontal 1-σ ellipse of a 3 × 3 ENU covariance (an estimate's, or F⁻¹)."""
    vals, vecs = np.linalg.eigh(p[:2, :2])
    major = vecs[:, 1]
    return Ellipse(
        semi_major_m=float(np.sqrt(max(vals[1], 0.0))),
        semi_minor_m=float(np.sqrt(max(vals[0], 0.0))),
        angle_rad=float(np.arctan2(major[1], major[0])),
        rms_3d_m=float(np.sqrt(np.trace(p))),
    )


def ring_radii(plan: Plan) -> dict[int, float]:
    """Each layer's ring radius ρ_q (m): from ``x`` when given, else from its slots."""
    if plan.x is not None and plan.layers is not None and len(plan.x) == 2 * len(plan.layers):
        return {q.index: float(plan.x[2 * q.index]) for q in plan.layers}
    out: dict[int, float] = {}
    if plan.target_enu_m is None:
        return out
    radial = radial_and_height(plan)
    for u, (rho, _) in zip(plan.uavs, radial, strict=True):
        out.setdefault(u.layer, rho)
    return out


def radial_and_height(plan: Plan) -> np.ndarray:
    """``(N, 2)``: each slot's distance from the target's layer axis and its height along
    the axis above the origin (m): the side view's coordinates."""
    target = np.array(plan.target_enu_m if plan.target_enu_m is not None else (0.0, 0.0, 0.0))
    n = axis_of(plan)
    d = slots_enu(plan) - target
    along = d @ n
    rho = np.linalg.norm(d - along[:, None] * n, axis=1)
    return np.stack([rho, slots_enu(plan) @ n], axis=1)


def side_coordinates(plan: Plan) -> np.ndarray:
    """``(N, 2)``: each slot seen across the layer axis: its e1 coordinate from the target
    and its height along the axis above the origin (m); both to one scale."""
    target = np.array(plan.target_enu_m if plan.target_enu_m is not None else (0.0, 0.0, 0.0))
    basis = basis_of(plan)
    slots = slots_enu(plan)
    return np.stack([(slots - target) @ basis[:, 0], slots @ basis[:, 2]], axis=1)


def ring_points(plan: Plan, layer: int, rho_m: float, n: int = 97) -> np.ndarray:
    """``(n, 3)`` ENU points of layer ``layer``'s ring (closed)."""
    basis = basis_of(plan)
    target = np.array(plan.target_enu_m if plan.target_enu_m is not None else (0.0, 0.0, 0.0))
    offsets = {q.index: q.offset_m for q in plan.layers or ()}
    offset = offsets.get(layer)
    if offset is None:
        heights = [float((np.array(u.enu_m) - target) @ basis[:, 2]) for u in plan.uavs]
        offset = float(
            np.mean([h for h, u in zip(heights, plan.uavs, strict=True) if u.layer == layer])
        )
    t = np.linspace(0.0, 2.0 * np.pi, n)
    centre = target + offset * basis[:, 2]
    return centre + rho_m * (np.cos(t)[:, None] * basis[:, 0] + np.sin(t)[:, None] * basis[:, 1])


def transit_path(start_enu: np.ndarray, slot_enu: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """``(3, 3)``: the mission's path in ENU: from the start, along the layer axis to the
    slot's layer, then across to the slot (climb or descend before crossing)."""
    start = np.asarray(start_enu, float)
    slot = np.asarray(slot_enu, float)
    n = np.asarray(axis, float)
    turn = start + ((slot - start) @ n) * n
    return np.stack([start, turn, slot])


def transit_paths(plan: Plan, starts: Mapping[int, np.ndarray]) -> dict[int, np.ndarray]:
    """Every UAV's :func:`transit_path` from ``starts`` (ENU by id; ids without one left out)."""
    n = axis_of(plan)
    return {
        u.id: transit_path(starts[u.id], np.array(u.enu_m), n) for u in plan.uavs if u.id in starts
    }
