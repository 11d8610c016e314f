"""The global start: a scan of every layer's radius and rotation, from the problem alone.

The objective depends on the layers only through per-layer sums: ``crlb`` through
F = Σ_q F_q(ρ_q, φ_q) (F_q the layer's Fisher information), ``paper`` through Σ_q U_q(ρ_q)
(the layer's unit GDOPs), and the transit term through Σ_q τ_q(ρ_q, φ_q). With the target
on the layer axis a layer turned by φ has F_q(ρ, φ) = R(φ) F_q(ρ, 0) R(φ)ᵀ (R the rotation
about the axis), U_q does not depend on φ, and
τ_q(ρ, φ) = μ (n_q ρ² + W_q − 2ρ (a_q(ρ) cos φ + b_q(ρ) sin φ)) with sums a_q, b_q over the
layer's UAVs. So a table of each layer at ``radii`` radii (one sensor evaluation per UAV and
radius) gives the cost of any layer at any (ρ_g, φ) in O(1), and a block-coordinate
descent over the grid — each layer in turn moved to the best of its ``radii`` × ``phases``
grid points, the others held, until no layer moves — is cheap. It is run from three
points, the UAVs' current formation ``x_init``, every ring at ρ_lo and every ring at ρ_hi,
and the best end is kept; where the common rotation is a symmetry (no transit term) the
whole formation is then turned back toward ``x_init`` (rotations weighted by layer size),
which changes no cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.core import formation as fm
from planner.core import kernels
from planner.core.objectives import Problem


@dataclass(frozen=True)
class _Tables:
    """Each layer's terms at the scan's radii, φ = 0 (layer frame (e1, e2, n))."""

    radii: list[np.ndarray]  # per layer (G,)
    info: list[np.ndarray]  # per layer (G, 3, 3), crlb
    units: list[np.ndarray]  # per layer (G,), paper
    transit: list[np.ndarray]  # per layer (G, 3): n ρ² + W, −2ρ a, −2ρ b (times μ)


def layer_scan(
    problem: Problem, *, radii: int = 33, phases: int = 72, sweeps: int = 20
) -> tuple[np.ndarray, float]:
    """The global start (module doc) and the evaluations it spent (global-cost units)."""
    tables = _tables(problem, radii)
    lo, hi = problem.constraints.rho_lo, problem.constraints.rho_hi
    init = np.array(problem.x_init, float)
    best_x, best_c = init, math.inf
    for rho in (init[0::2], lo, hi):
        x0 = np.array(init)
        x0[0::2] = rho
        x, c = _descend(problem, tables, x0, phases, sweeps)
        if c < best_c:
            best_x, best_c = x, c
    if problem.transit_weight == 0.0:
        best_x = _turn_toward(problem, best_x, init)
    return problem.project(best_x), float(radii + 3)


def _tables(problem: Problem, radii: int) -> _Tables:
    out: tuple[list, list, list, list] = ([], [], [], [])
    for q, layer in enumerate(problem.formation.layers):
        span = layer.rho_hi_m > layer.rho_lo_m
        grid = np.linspace(layer.rho_lo_m, layer.rho_hi_m, radii if span else 1)
        rows = [_layer_terms(problem, q, float(rho)) for rho in grid]
        out[0].append(grid)
        out[1].append(np.array([r[0] for r in rows]))
        out[2].append(np.array([r[1] for r in rows]))
        out[3].append(np.array([r[2] for r in rows]))
    return _Tables(*out)


def _layer_terms(problem: Problem, q: int, rho: float) -> tuple[np.ndarray, float, np.ndarray]:
    """Layer q at radius ρ, φ = 0: (F_q in the layer frame, Σ of its unit GDOPs, transit row)."""
    f, geo = problem.formation, problem.geometry
    rows = np.flatnonzero(geo.layer == q)  # slot order
    p = fm.layer_slots(f, q, rho, 0.0)
    info = np.zeros((3, 3))
    units = 0.0
    if problem.objective == "crlb":
        d = f.target_enu_m - p
        fi = kernels.sensor_information(d, geo.sigma[rows], problem.error_model, problem.axis)
        info = f.basis.T @ fi.sum(axis=0) @ f.basis
    else:
        pairs = np.array([(k, k + 1) for k in range(len(rows) - 1)], dtype=int).reshape(-1, 2)
        cost, _ = kernels.unit_costs(
            p, f.target_enu_m, geo.sigma[rows], pairs, problem.form, f.baseline_m, False
        )
        units = float(np.sum(cost))
    return info, units, _transit_row(problem, q, rows, rho)


def _rotated(info: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """R(φ) F R(φ)ᵀ, R the rotation about the layer axis: F ``(..., 3, 3)``, φ ``(H,)``
    → ``(..., H, 3, 3)``."""
    c, s = np.cos(phi), np.sin(phi)
    rot = np.zeros((len(phi), 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = c, -s, s, c
    rot[:, 2, 2] = 1.0
    return rot @ np.asarray(info)[..., None, :, :] @ np.swapaxes(rot, 1, 2)


def _trace_inverse(m: np.ndarray) -> np.ndarray:
    """tr(M⁻¹) of symmetric 3 × 3 matrices ``(..., 3, 3)`` (cofactors); inf where M is not
    positive definite."""
    a, b, c = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    d, e, f = m[..., 0, 1], m[..., 0, 2], m[..., 1, 2]
    c00, c11, c22 = b * c - f * f, a * c - e * e, a * b - d * d
    det = a * c00 - d * (d * c - e * f) + e * (d * f - b * e)
    ok = (a > 0.0) & (c22 > 0.0) & (det > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ok, (c00 + c11 + c22) / det, math.inf)


def _descend(
    problem: Problem, tables: _Tables, x0: np.ndarray, phases: int, sweeps: int
) -> tuple[np.ndarray, float]:
    """Block-coordinate descent over the layers' grids from x0: (end, its cost)."""
    x = np.array(x0, float)
    cur = [_layer_terms(problem, q, float(x[2 * q])) for q in range(problem.dim // 2)]
    info = [_rotated(c[0], x[2 * q + 1 : 2 * q + 2])[0] for q, c in enumerate(cur)]
    units = [c[1] for c in cur]
    tau = [_tau(c[2], x[2 * q + 1]) for q, c in enumerate(cur)]
    crlb = problem.objective == "crlb"

    def total(f_sum: np.ndarray, u_sum: float, t_sum: float) -> float:
        acc = float(np.sqrt(_trace_inverse(f_sum))) if crlb else u_sum
        return acc + t_sum

    cost = total(sum(info), sum(units), sum(tau))
    steps = 2.0 * math.pi * np.arange(phases) / phases
    for _ in range(sweeps):
        moved = False
        for q in range(len(cur)):
            phi = x[2 * q + 1] + steps
            cand_f = sum(info) - info[q] + _rotated(tables.info[q], phi)  # (G, H, 3, 3)
            acc = (
                np.sqrt(_trace_inverse(cand_f))
                if crlb
                else (sum(units) - units[q] + tables.units[q][:, None] + 0.0 * phi)
            )
            row = tables.transit[q]
            t_q = row[:, 0:1] + row[:, 1:2] * np.cos(phi) + row[:, 2:3] * np.sin(phi)
            cand = acc + (sum(tau) - tau[q]) + t_q
            g, h = np.unravel_index(int(np.argmin(cand)), cand.shape)
            if cand[g, h] < cost - 1e-12 * abs(cost):
                x[2 * q], x[2 * q + 1] = tables.radii[q][g], phi[h]
                info[q] = _rotated(tables.info[q][g], phi[h : h + 1])[0]
                units[q], tau[q] = float(tables.units[q][g]), float(t_q[g, h])
                cost, moved = float(cand[g, h]), True
        if not moved:
            break
    return x, cost


def _tau(row: np.ndarray, phi: float) -> float:
    return float(row[0] + row[1] * math.cos(phi) + row[2] * math.sin(phi))


def _turn_toward(problem: Problem, x: np.ndarray, init: np.ndarray) -> np.ndarray:
    """x with every rotation turned by the common δ that brings it closest to ``init``'s
    (circular mean of the differences weighted by layer size): the cost does not change."""
    sizes = np.array([layer.size for layer in problem.formation.layers], float)
    diff = init[1::2] - x[1::2]
    delta = math.atan2(float(np.sum(sizes * np.sin(diff))), float(np.sum(sizes * np.cos(diff))))
    out = np.array(x)
    out[1::2] = out[1::2] + delta
    return out


def _transit_row(problem: Problem, q: int, rows: np.ndarray, rho: float) -> np.ndarray:
    """μ (n ρ² + W), −2μρ a, −2μρ b of layer q at radius ρ (τ = [0] + [1] cos φ + [2] sin φ)."""
    mu = problem.transit_weight
    if mu <= 0.0:
        return np.zeros(3)
    f, geo = problem.formation, problem.geometry
    e1, e2, n = f.basis.T
    centre = f.target_enu_m + f.layers[q].offset_m * n
    by_row = {r: uid for uid, r in problem.owner_row.items()}
    w = np.array([problem.current_by_id[by_row[int(r)]] for r in rows]) - centre
    a, b = w @ e1, w @ e2
    step = fm.ring_step(rho, f.baseline_m) if len(rows) > 1 else 0.0
    theta = geo.k[rows] * step
    sum_a = float(np.sum(a * np.cos(theta) + b * np.sin(theta)))
    sum_b = float(np.sum(b * np.cos(theta) - a * np.sin(theta)))
    return mu * np.array(
        [len(rows) * rho**2 + float(np.sum(w * w)), -2.0 * rho * sum_a, -2.0 * rho * sum_b]
    )
