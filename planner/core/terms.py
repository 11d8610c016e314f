"""Each UAV's own terms of the objective: what a DSSPA node evaluates per round, O(1) work.

``crlb``. The network Fisher information is a sum over the UAVs, F(x) = Σ_i F_i(p_i(x)),
and UAV i's slot p_i depends only on its own layer's (ρ_q, φ_q). With G = sqrt(tr F⁻¹) and
A = F⁻², dG = −tr(A dF)/(2G), so

    ∂G/∂x_k = Σ_i g_i,k,   g_i,k = −tr(A ∂F_i/∂x_k)/(2G) = (∂_d tr(A F_i(d))/(2G)) · ∂p_i/∂x_k

(d = T − p_i; ∂p_i/∂x_k from :mod:`planner.core.slots`), zero for every x_k but UAV i's own
layer's two. Node i needs F itself only through A and G: given an estimate F̂ of the total
(agreed by push-sum, :mod:`planner.core.dsspa`), its own F_i(p_i) and g_i through F̂ cost
one sensor's worth of work. Its cost share is Ĝ/N. The derivation is in docs/dsspa.md.

``paper``. Node i's share is half of the ≤ 2 units its slot belongs to (as in
:mod:`planner.core.objectives`); only its layer's entries of x move them. It tracks no
information matrix (``fisher`` is zero).

Transit, both: + μ |p_i − p_i,now|², gradient 2μ (p_i − p_i,now) · ∂p_i/∂x.
Everything is vectorised over M nodes (one node: M = 1), each at its own copy and target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.core import formation as fm
from planner.core import kernels
from planner.core.objectives import Problem


@dataclass(frozen=True)
class Terms:
    """Node terms of M nodes.

    Attributes:
        cost: each node's share of the cost at its copy ``(M,)`` (Ĝ/N or its units, plus
            its transit term).
        fisher: its own Fisher information F_i, packed ``(M, 6)`` (:func:`kernels.sym_pack`;
            zero for ``paper``).
        grad: its own gradient g_i ``(M, n)``, nonzero in its layer's two entries only.
    """

    cost: np.ndarray
    fisher: np.ndarray
    grad: np.ndarray


def rows_of(problem: Problem, ids: list[int] | tuple[int, ...]) -> np.ndarray:
    """The slot rows (fixed ownership) of node ids ``(M,)``."""
    return np.array([problem.owner_row[i] for i in ids], dtype=int)


def own_information(
    problem: Problem, rows: np.ndarray, xs: np.ndarray, targets: np.ndarray
) -> np.ndarray:
    """F_i of each node's own slot at its copy ``xs`` ``(M, n)`` and target ``(M, 3)``,
    packed ``(M, 6)`` (zero for the ``paper`` objective)."""
    if problem.objective != "crlb":
        return np.zeros((len(rows), 6))
    p, _, _ = _own_slots(problem, rows, xs)
    geo = problem.geometry
    d = np.asarray(targets, float) - p
    return kernels.sym_pack(
        kernels.sensor_information(d, geo.sigma[rows], problem.error_model, problem.axis)
    )


def node_terms(
    problem: Problem,
    rows: np.ndarray,
    xs: np.ndarray,
    targets: np.ndarray,
    offset: np.ndarray | None = None,
    scale: np.ndarray | None = None,
) -> Terms:
    """The terms of M nodes, each at its copy ``xs`` ``(M, n)`` with its target ``(M, 3)``.

    ``crlb``: the total information used is F̂ = offset + scale · F_i (packed ``(M, 6)`` and
    ``(M,)``: the node's tracked estimate with its own current term in it).
    """
    xs = np.atleast_2d(np.asarray(xs, float))
    targets = np.atleast_2d(np.asarray(targets, float))
    rows = np.asarray(rows, dtype=int)
    if problem.objective == "paper":
        return _paper(problem, rows, xs, targets)
    if offset is None or scale is None:
        raise ValueError("the crlb terms need the tracked total (offset, scale)")
    p, j_rho, j_phi = _own_slots(problem, rows, xs)
    cost, fisher, dp = _crlb(problem, rows, targets - p, offset, scale)
    cost, dp = _transit(problem, rows, p, cost, dp)
    q = problem.geometry.layer[rows]
    m = np.arange(len(rows))
    grad = np.zeros((len(rows), problem.dim))
    grad[m, 2 * q] = np.einsum("ij,ij->i", dp, j_rho)
    grad[m, 2 * q + 1] = np.einsum("ij,ij->i", dp, j_phi)
    return Terms(cost, fisher, grad)


def total_information(problem: Problem, x: np.ndarray, target: np.ndarray | None = None):
    """F(x) = Σ_i F_i of the whole formation at decision x, packed ``(6,)`` (zero for
    ``paper``); default target: the true one."""
    if problem.objective != "crlb":
        return np.zeros(6)
    t = problem.formation.target_enu_m if target is None else np.asarray(target, float)
    p = fm.slot_positions(np.asarray(x, float), problem.formation)
    info = kernels.sensor_information(
        t - p, problem.geometry.sigma, problem.error_model, problem.axis
    )
    return kernels.sym_pack(info.sum(axis=0))


# --- internals --------------------------------------------------------------------------


def _ids(problem: Problem, rows: np.ndarray) -> list[int]:
    by_row = problem.__dict__.get("_uid_by_row")
    if by_row is None:
        by_row = {r: uid for uid, r in problem.owner_row.items()}
        object.__setattr__(problem, "_uid_by_row", by_row)
    return [by_row[int(r)] for r in rows]


def _own_slots(problem: Problem, rows: np.ndarray, xs: np.ndarray):
    p, j_rho, j_phi = problem.geometry.rows_batch(
        np.atleast_2d(xs), rows[:, None], problem.formation.baseline_m
    )
    return p[:, 0], j_rho[:, 0], j_phi[:, 0]


def _crlb(problem: Problem, rows, d, offset, scale):
    """((Ĝ/N, F_i packed), ∂(Ĝ)/∂p_i) with F̂ = offset + scale · F_i."""
    geo = problem.geometry
    sig = geo.sigma[rows]
    own = kernels.sensor_information(d, sig, problem.error_model, problem.axis)
    total = kernels.sym_unpack(offset) + np.asarray(scale, float)[:, None, None] * own
    g_hat, a_mat = kernels.gdop_and_weight(total)
    grad_d = kernels.trace_gradient(d, sig, a_mat, problem.error_model, problem.axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        dp = np.where(np.isfinite(g_hat)[:, None], grad_d / (2.0 * g_hat)[:, None], 0.0)
    return g_hat / problem.n_uavs, kernels.sym_pack(own), dp


def _transit(problem: Problem, rows, p, cost, dp):
    """Add μ |p_i − p_i,now|² to the costs and its gradient to ∂/∂p_i."""
    if problem.transit_weight <= 0.0:
        return cost, dp
    now = np.array([problem.current_by_id[uid] for uid in _ids(problem, rows)])
    diff = p - now
    mu = problem.transit_weight
    return cost + mu * np.einsum("ij,ij->i", diff, diff), dp + 2.0 * mu * diff


def _paper(problem: Problem, rows: np.ndarray, xs: np.ndarray, targets: np.ndarray) -> Terms:
    """``paper`` terms: only the ≤ 3 slots each node's units touch (all in its layer)."""
    geo = problem.geometry
    m = len(rows)
    k = geo.k[rows].astype(int)
    size = geo.sizes[geo.layer[rows]]
    # the node's units (row − 1, row) and (row, row + 1) where they exist
    left = np.stack([rows - 1, rows], axis=1)
    right = np.stack([rows, rows + 1], axis=1)
    pairs = np.stack([left, right], axis=1)  # (M, 2, 2)
    valid = np.stack([k > 0, k < size - 1], axis=1)  # (M, 2)
    pairs = np.where(valid[..., None], pairs, rows[:, None, None])
    cols = np.concatenate([pairs.reshape(m, 4), rows[:, None]], axis=1)  # (M, 5)
    p, j_rho, j_phi = geo.rows_batch(xs, cols, problem.formation.baseline_m)
    t = targets[:, None, :]
    sig = geo.sigma
    cost, g_i, g_j = kernels.unit_kernel(
        t - p[:, 0:4:2],
        t - p[:, 1:4:2],
        sig[pairs[..., 0]] ** 2,
        sig[pairs[..., 1]] ** 2,
        problem.form,
        problem.formation.baseline_m,
    )
    half = 0.5 * valid
    with np.errstate(invalid="ignore"):
        costs = np.sum(np.where(valid, half * cost, 0.0), axis=1)
    dp = np.zeros_like(p)
    dp[:, 0:4:2] = np.where(valid[..., None], half[..., None] * g_i, 0.0)
    dp[:, 1:4:2] = np.where(valid[..., None], half[..., None] * g_j, 0.0)
    costs, dp[:, 4] = _transit(problem, rows, p[:, 4], costs, dp[:, 4])
    q = geo.layer[rows]
    grads = np.zeros((m, problem.dim))
    grads[np.arange(m), 2 * q] = np.einsum("mkj,mkj->m", dp, j_rho)
    grads[np.arange(m), 2 * q + 1] = np.einsum("mkj,mkj->m", dp, j_phi)
    return Terms(costs, np.zeros((m, 6)), grads)
