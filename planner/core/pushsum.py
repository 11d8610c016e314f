"""Push-sum arithmetic shared by the node step and the vectorised simulation.

Elementwise numpy on one node ``(n,)`` or a stack ``(M, n)``: the relative distance of two
decision vectors, fusion of rotations on the circle, and the descent of the decision mass
with its trust region and the box.
"""

from __future__ import annotations

import math

import numpy as np

from planner.core.formation import ConstraintSet, wrap_angle

_TWO_PI = 2.0 * math.pi


def distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Relative distance of each row of ``a`` ``(..., n)`` to ``b``:
    max_q max(|Δρ_q| / ρ_q, |wrap(Δφ_q)|), ρ_q the larger of the two radii (an angle
    difference of ε rad moves a UAV by ερ, so both terms are relative displacements)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    ra, rb = a[..., 0::2], b[..., 0::2]
    d_rho = np.abs(ra - rb) / np.maximum(np.abs(ra), np.abs(rb))
    d_phi = np.abs(wrap_angle(a[..., 1::2] - b[..., 1::2]))
    return np.maximum(d_rho.max(axis=-1), d_phi.max(axis=-1))


def distance(a: np.ndarray, b: np.ndarray) -> float:
    """The largest of :func:`distances` (a single vector or a stack ``(k, n)``)."""
    return float(np.max(distances(a, b), initial=0.0))


def unwrap_shares(dz: np.ndarray, dy: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Received mass increments ``dz`` ``(..., n)`` with their rotations unwrapped to within
    π of the receiver's own ``ref`` ``(..., n)`` (where dy > 0): fusion on the circle."""
    dz = np.array(dz, float)
    dy = np.asarray(dy, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        ang = dz[..., 1::2] / dy[..., None]
    off = ang - ref[..., 1::2]
    bad = (dy[..., None] > 0.0) & (np.abs(off) > math.pi)
    if np.any(bad):
        fixed = ref[..., 1::2] + np.remainder(off + math.pi, _TWO_PI) - math.pi
        dz[..., 1::2] = np.where(bad, fixed * dy[..., None], dz[..., 1::2])
    return dz


def step_lengths(ratio: np.ndarray, step: np.ndarray) -> np.ndarray:
    """The relative length of a step ``(..., n)`` from ``ratio``: max_q max(|dρ_q|, ρ_q |dφ_q|)
    / ρ_q, ρ_q the radius before the step (a UAV of layer q moves ρ_q |dφ_q| metres by the
    rotation). Unlike :func:`distances` of the two points this is linear in the step (no
    larger radius in the denominator, no wrap of the rotation: a step of 2π + ε is not
    short), so scaling the step by ``trust / length`` makes its length ``trust``."""
    rho = np.abs(np.asarray(ratio, float)[..., 0::2])
    d = np.abs(np.asarray(step, float))
    return np.maximum(d[..., 0::2] / rho, d[..., 1::2]).max(axis=-1)


def descend(
    z: np.ndarray, y: np.ndarray, step: np.ndarray, c: ConstraintSet, trust: float
) -> tuple[np.ndarray, np.ndarray]:
    """The decision mass after a step of its ratio by −``step`` ``(..., n)``: returns
    (mass, ratio).

    The step is shortened to a length (:func:`step_lengths`) of at most ``trust``: every
    radius moves by at most ``trust`` ρ_q and every UAV by at most ``trust`` ρ_q metres
    along its ring; then the radii of the ratio are clipped to the box and the mass
    follows: z ← y · Ω_ρ(z/y − s d). A step that is not finite (a degenerate model) is not
    taken: the ratio stays where it is.
    """
    y = np.asarray(y, float)[..., None]
    ratio = z / y
    step = np.asarray(step, float)
    finite = np.isfinite(step).all(axis=-1)
    step = np.where(finite[..., None], step, 0.0)
    far = step_lengths(ratio, step)
    with np.errstate(divide="ignore", invalid="ignore"):
        shrink = np.where(far > trust, trust / far, 1.0)
    ratio = ratio - shrink[..., None] * step
    ratio[..., 0::2] = np.minimum(np.maximum(ratio[..., 0::2], c.rho_lo), c.rho_hi)
    return y * ratio, ratio
