"""The network's model at the common start and each node's linearisation: DSSPA's control
variates.

At the start x_s every node knows (from the problem alone) the totals F₀ = F(x_s) and
∇Φ(x_s), the Jacobian D = ∂F/∂x and the Hessian H of the global cost, and its own
linearisation: F_i(x_s), D_i = ∂F_i/∂x (its layer's two columns), g_i(x_s) and
K_i = dg_i/dx, the mean-field derivative of its gradient (every copy moving together, so
that F moves by D dx):

    K_i = ∂g_i/∂x |_F + (∂g_i/∂F) D,        D = Σ_i D_i,   H = Σ_i K_i.

The push-sum trackers then carry only what the model misses, the residuals

    w_i(x) = F_i(x) − F_i(x_s) − D_i (x − x_s),
    u_i(x) = g_i(x) − g_i(x_s) − K_i (x − x_s),

and a node estimates F̂ = F₀ + D (x − x_s) + N r_F / y and ∇̂Φ = ∇Φ(x_s) + H (x − x_s) + N r_g / y.
Both are exact once the copies agree (Σ_i w_i and Σ_i u_i complete the model), and a
node's own move changes its residuals only to second order: without the model a node's
own term would enter its own estimate N times over and the loop gain of that feedback
(measured: 100–1800 times the step at the paper's experiments) would forbid any useful
constant step. Derivatives are central differences (relative step 1e-4, 1e-5 for F); the
model only has to be consistent (H = Σ K_i, D = Σ D_i exactly), not exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.core import terms
from planner.core.formation import wrap_angle
from planner.core.objectives import Problem

_H_REL = 1e-4
_F_REL = 1e-5


@dataclass(frozen=True)
class NodeModel:
    """The linearisation of M nodes at the start (arrays over the nodes).

    Attributes:
        fisher: F_i(x_s) packed ``(M, 6)``.
        fisher_jac: D_i ``(M, 6, 2)`` (columns: the node's ρ_q, φ_q).
        grad: g_i(x_s) ``(M, n)``.
        grad_jac: the rows 2q, 2q+1 of K_i ``(M, 2, n)``.
        layer: q of each node ``(M,)``.
        own_curvature: ∂g_i/∂x of its own two coordinates with F held ``(M, 2)``: how
            its gradient moves when its copy moves alone.
    """

    fisher: np.ndarray
    fisher_jac: np.ndarray
    grad: np.ndarray
    grad_jac: np.ndarray
    layer: np.ndarray
    own_curvature: np.ndarray


def _wrapped(x: np.ndarray) -> np.ndarray:
    """x with its rotations wrapped (a copy): the model's points are wrapped, so that the
    differences' steps ±1e-4 rad are not lost to the rounding of a large angle."""
    out = np.array(x, float)
    out[..., 1::2] = wrap_angle(out[..., 1::2])
    return out


def finite(model: NetworkModel) -> bool:
    """Whether every number of the network's model is finite (a degenerate point, or a
    copy gone astray, gives NaN or inf; :func:`descent_matrix` and
    :func:`planner.core.dsspa.relinearise` then fall back)."""
    return all(
        bool(np.isfinite(a).all())
        for a in (model.fisher, model.fisher_jac, model.gradient, model.hessian)
    ) and bool(np.isfinite(model.local_curvature).all())


def _steps(problem: Problem, x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Central-difference steps of each node's (ρ_q, φ_q) ``(M, 2)``."""
    return np.stack([_H_REL * x[2 * q], np.full(len(q), _H_REL)], axis=1)


def _shifted(
    problem: Problem, x: np.ndarray, q: np.ndarray, a: int, h: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Copies of x with each node's own coordinate 2q + a moved by ±h (the lower radius
    kept inside the box): (x⁺ ``(M, n)``, x⁻, the actual spans x⁺ − x⁻ ``(M,)``)."""
    m = np.arange(len(q))
    col = 2 * q + a
    xp = np.tile(x, (len(q), 1))
    xm = xp.copy()
    xp[m, col] += h
    xm[m, col] -= h
    if a == 0:
        lo = problem.constraints.rho_lo[q] * (1.0 + 1e-12)
        xm[m, col] = np.maximum(xm[m, col], lo)
    return xp, xm, xp[m, col] - xm[m, col]


def node_model(
    problem: Problem, rows: np.ndarray, x_s: np.ndarray, fisher0: np.ndarray, jac: np.ndarray
) -> NodeModel:
    """The linearisation of the nodes with slot ``rows`` at x_s (true target), given the
    total F₀ packed ``(6,)`` and its Jacobian D ``(6, n)``."""
    rows = np.asarray(rows, dtype=int)
    x_s = _wrapped(x_s)
    m, n = len(rows), problem.dim
    q = problem.geometry.layer[rows]
    idx = np.arange(m)
    t = np.tile(problem.formation.target_enu_m, (m, 1))
    xs = np.tile(x_s, (m, 1))
    f_tot = np.tile(fisher0, (m, 1))
    zero = np.zeros(m)

    def grad(x_rows: np.ndarray, total: np.ndarray) -> np.ndarray:
        g = terms.node_terms(problem, rows, x_rows, t, total, zero).grad
        return np.stack([g[idx, 2 * q], g[idx, 2 * q + 1]], axis=1)  # (M, 2)

    f_own = terms.own_information(problem, rows, xs, t)
    g_own = terms.node_terms(problem, rows, xs, t, f_tot, zero).grad
    d_own = np.zeros((m, 6, 2))
    k_own = np.zeros((m, 2, n))
    h = _steps(problem, x_s, q)
    for a in range(2):
        xp, xm, span = _shifted(problem, x_s, q, a, h[:, a])
        d_own[:, :, a] = (
            terms.own_information(problem, rows, xp, t)
            - terms.own_information(problem, rows, xm, t)
        ) / span[:, None]
        k_own[idx, :, 2 * q + a] = (grad(xp, f_tot) - grad(xm, f_tot)) / span[:, None]
    curvature = np.stack([k_own[idx, 0, 2 * q], k_own[idx, 1, 2 * q + 1]], axis=1)
    if problem.objective == "crlb":
        scale = _F_REL * float(np.max(np.abs(fisher0)))
        dg_df = np.zeros((m, 2, 6))
        for e in range(6):
            step = np.zeros(6)
            step[e] = scale
            dg_df[:, :, e] = (grad(xs, f_tot + step) - grad(xs, f_tot - step)) / (2.0 * scale)
        k_own += np.einsum("mae,en->man", dg_df, jac)
    return NodeModel(f_own, d_own, g_own, k_own, q, curvature)


@dataclass(frozen=True)
class NetworkModel:
    """The totals of the model at x_s: F₀ ``(6,)``, D ``(6, n)``, ∇Φ(x_s) ``(n,)``, H
    ``(n, n)`` (H = Σ K_i, not symmetrised), Σ_i |K_i,kk| ``(n,)`` (the scale of the nodes'
    own curvatures), and the sensor evaluations spent (in units of the global cost's N)."""

    fisher: np.ndarray
    fisher_jac: np.ndarray
    gradient: np.ndarray
    hessian: np.ndarray
    local_curvature: np.ndarray
    evaluations: float


def network_model(problem: Problem, x_s: np.ndarray) -> NetworkModel:
    """:class:`NetworkModel` of ``problem`` at x_s: every node's linearisation, summed."""
    ids = problem.uav_ids
    rows = terms.rows_of(problem, ids)
    m, n = len(rows), problem.dim
    t = np.tile(problem.formation.target_enu_m, (m, 1))
    x_s = _wrapped(x_s)
    f_own = terms.own_information(problem, rows, np.tile(x_s, (m, 1)), t)
    fisher0 = f_own.sum(axis=0)
    q = problem.geometry.layer[rows]
    jac = np.zeros((6, n))
    h = _steps(problem, x_s, q)
    for a in range(2):
        xp, xm, span = _shifted(problem, x_s, q, a, h[:, a])
        d = (
            terms.own_information(problem, rows, xp, t)
            - terms.own_information(problem, rows, xm, t)
        ) / span[:, None]
        np.add.at(jac.T, 2 * q + a, d)
    model = node_model(problem, rows, x_s, fisher0, jac)
    hess = np.zeros((n, n))
    np.add.at(hess, 2 * q, model.grad_jac[:, 0, :])
    np.add.at(hess, 2 * q + 1, model.grad_jac[:, 1, :])
    local = np.zeros(n)
    np.add.at(local, 2 * q, np.abs(model.own_curvature[:, 0]))
    np.add.at(local, 2 * q + 1, np.abs(model.own_curvature[:, 1]))
    evaluations = 5.0 + 4.0 + (12.0 if problem.objective == "crlb" else 0.0) + 1.0
    return NetworkModel(fisher0, jac, model.grad.sum(axis=0), hess, local, evaluations)


LOCAL_FLOOR = 0.1
"""The curvature a preconditioner entry assumes at least, as a fraction of the nodes' own."""
FLAT = 1e-7
"""Eigenvalues of K below FLAT · λ_max are flat directions (:func:`descent_matrix`)."""


def descent_matrix(
    problem: Problem,
    x0: np.ndarray,
    model: NetworkModel,
    *,
    scale: float = 1.0,
    reach: float = 30.0,
) -> tuple[np.ndarray, float, np.ndarray]:
    """(P, α, S) at x0 from the model's Hessian H (see the module doc).

    P_k = N / max(H_kk, 0.1 Σ_i |K_i,kk|), capped at P̄_k = reach · κ / M_k,
    M = diag(1, ρ_0², 1, ρ_1², …) (a rotation dφ moves a UAV ρ dφ metres) and
    κ = N l / sqrt(∇Φᵀ M⁻¹ ∇Φ) (N l² / Φ if ∇Φ = 0): a direction without curvature of
    its own moves no faster than the nodes' own terms allow. α = scale / λ_max(K_FF), α ≤
    scale, K = (P/N)^½ H_sym (P/N)^½ on the free coordinates F (all but the radii held at a
    bound by a gradient pointing out, which the box clips anyway);
    S = α (P/N)^½ (I − V Vᵀ) (P/N)^½, V the eigenvectors of K_FF whose eigenvalue is
    below ``FLAT`` times the largest of K.

    A model that is not finite (:func:`finite`), or whose K has no eigen-decomposition,
    gives the safe step S = 0 (the copies stay; P = 0, α = scale): a node never crashes
    on a degenerate model.
    """
    x0 = np.asarray(x0, float)
    if not (finite(model) and np.isfinite(x0).all()):
        return _standstill(problem, scale)
    metric = np.ones(problem.dim)
    metric[1::2] = x0[0::2] ** 2
    g = model.gradient
    norm = float(np.sqrt(np.sum(g * g / metric)))
    n, base = problem.n_uavs, problem.formation.baseline_m
    if norm > 0.0 and math.isfinite(norm):
        kappa = n * base / norm
    else:
        kappa = n * base**2 / max(abs(problem.global_cost(x0)), 1e-300)
    cap = reach * kappa / metric
    hess = 0.5 * (model.hessian + model.hessian.T)
    curv = np.maximum(np.diag(hess), LOCAL_FLOOR * model.local_curvature)
    p = cap.copy()
    ok = curv > 0.0
    p[ok] = np.minimum(cap[ok], n / curv[ok])
    root = np.sqrt(p / n)
    free = ~held(problem, x0, g)
    k_all = root[:, None] * hess * root[None, :]
    if not np.isfinite(k_all).all():
        return _standstill(problem, scale)
    try:
        top = float(np.max(np.abs(np.linalg.eigvalsh(k_all))))
        lam, vec = np.linalg.eigh(k_all[np.ix_(free, free)])
    except np.linalg.LinAlgError:
        return _standstill(problem, scale)
    curved = np.abs(lam) > FLAT * top
    big = float(lam[-1]) if len(lam) else 0.0
    alpha = scale / big if curved.any() and big > 0.0 and math.isfinite(big) else scale
    keep = np.eye(problem.dim)
    flat = vec[:, ~curved]
    keep[np.ix_(free, free)] -= flat @ flat.T
    return p, alpha, alpha * root[:, None] * keep * root[None, :]


def _standstill(problem: Problem, scale: float) -> tuple[np.ndarray, float, np.ndarray]:
    """:func:`descent_matrix`'s fallback on a degenerate model: (P = 0, scale, S = 0)."""
    return np.zeros(problem.dim), float(scale), np.zeros((problem.dim, problem.dim))


@dataclass(frozen=True)
class LocalModel:
    """The model a node descends with: where it was made and what the node knows there.

    Attributes:
        anchor: the linearisation point ``(n,)`` (x_s, or the node's copy where it
            re-linearised).
        network: the network's totals there (:class:`NetworkModel`).
        step: the step matrix S ``(n, n)`` (:func:`descent_matrix`).
        own: the node's own linearisation (a :class:`NodeModel` of one row).
    """

    anchor: np.ndarray
    network: NetworkModel
    step: np.ndarray
    own: NodeModel

    @staticmethod
    def at(problem: Problem, node_id: int, x: np.ndarray, *, scale: float) -> LocalModel:
        """The model of node ``node_id`` made at x (O(N): the whole network's sums)."""
        x = _wrapped(x)
        net = network_model(problem, x)
        _, _, step = descent_matrix(problem, x, net, scale=scale)
        rows = np.array([problem.owner_row[node_id]])
        return LocalModel(x, net, step, node_model(problem, rows, x, net.fisher, net.fisher_jac))

    @property
    def usable(self) -> bool:
        """Whether the model is finite throughout (else a node keeps the one it has)."""
        own = self.own
        return (
            finite(self.network)
            and bool(np.isfinite(self.step).all())
            and all(
                bool(np.isfinite(a).all())
                for a in (own.fisher, own.fisher_jac, own.grad, own.grad_jac, own.own_curvature)
            )
        )

    def offset(self, v: np.ndarray) -> np.ndarray:
        """v − anchor, rotations wrapped."""
        d = np.array(v - self.anchor, float)
        d[..., 1::2] = wrap_angle(d[..., 1::2])
        return d

    def fisher(self, dv: np.ndarray) -> np.ndarray:
        """The model's total F₀ + D dv."""
        return self.network.fisher + self.network.fisher_jac @ dv

    def gradient(self, dv: np.ndarray) -> np.ndarray:
        """The model's ∇Φ(anchor) + H dv."""
        return self.network.gradient + self.network.hessian @ dv

    def own_fisher(self, dv: np.ndarray) -> np.ndarray:
        """The model's part of the node's own F_i: F_i(anchor) + D_i dv_own."""
        q = int(self.own.layer[0])
        return self.own.fisher[0] + self.own.fisher_jac[0] @ dv[2 * q : 2 * q + 2]

    def own_gradient(self, dv: np.ndarray) -> np.ndarray:
        """The model's part of the node's own g_i ``(n,)``: g_i(anchor) + K_i dv."""
        q = int(self.own.layer[0])
        out = np.array(self.own.grad[0])
        out[2 * q : 2 * q + 2] += self.own.grad_jac[0] @ dv
        return out


def held(problem: Problem, x: np.ndarray, gradient: np.ndarray) -> np.ndarray:
    """The coordinates held by the box at x ``(n,)`` bool: radii at a bound whose gradient
    points out of the box."""
    c = problem.constraints
    rho, g = np.asarray(x, float)[0::2], np.asarray(gradient, float)[0::2]
    out = np.zeros(problem.dim, bool)
    out[0::2] = ((rho <= c.rho_lo) & (g > 0.0)) | ((rho >= c.rho_hi) & (g < 0.0))
    return out
