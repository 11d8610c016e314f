"""Centralised reference solver for the planning problem (multi-start bounded optimisation).

Minimises the global cost F(x) = Σ_i f_i(x) (``problem.global_cost``, evaluated at the
true target) over the constraint set X: ρ_q ∈ [ρ_lo,q, ρ_hi,q], φ_q an angle.

Method:

1. **Symmetry.** With no transit term (μ = 0) the target lies on the axis of every ring,
   so rotating all layers together leaves F unchanged (both error models are invariant
   under rotation about the layer axis). φ_0 is then fixed (at ``anchor_rad``) and only
   the relative rotations φ_q − φ_0 are searched. The search dimension is
   k = 2(Q+1) − 1 with μ = 0 and 2(Q+1) otherwise.
2. **Scaling.** Radii are searched as z_q = (ρ_q − ρ_lo,q) / (ρ_hi,q − ρ_lo,q) ∈ [0, 1];
   rotations are unbounded (F is 2π-periodic in each) and wrapped at the end.
3. **Exhaustive where small.** k = 1 (one layer, μ = 0): a dense scan of ρ followed by a
   bounded scalar refinement around the best grid point — effectively exact.
   k ≤ ``grid_max_dim``: a full grid (``grid_points`` per radius, ``2·grid_points`` per
   angle), whose ``grid_starts`` best points seed the local solver.
4. **Multi-start.** ``starts`` further starting points from a scrambled Sobol sequence
   over the scaled box (seeded), plus the all-ρ_lo and all-ρ_hi corners and any ``x0``.
5. **Local solve.** L-BFGS-B with the analytic gradient ``problem.global_gradient``
   (projected-gradient tolerance ``gtol``, relative cost tolerance ``ftol``); the best
   local solution is polished once more from its own end point.

The problem object needs ``formation``, ``transit_weight``, ``global_cost(x)``,
``global_cost_and_gradient(x)`` and ``gdop_m(x)`` (see :mod:`planner.core.objectives`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize, minimize_scalar
from scipy.stats import qmc

from planner.core.formation import wrap_angle
from planner.core.status import Status


class ReferenceStatus(Status):
    """Status codes of :class:`ReferenceResult`."""

    SUCCESS = 0, "converged", True
    """The best local solve met its tolerance (or the exact 1-D scan was used)."""
    ITERATION_LIMIT = 1, "best local solve stopped at its iteration limit", False
    NO_FINITE_START = 2, "no starting point had a finite cost", False


SUCCESS = ReferenceStatus.SUCCESS
ITERATION_LIMIT = ReferenceStatus.ITERATION_LIMIT
NO_FINITE_START = ReferenceStatus.NO_FINITE_START


@dataclass(frozen=True)
class ReferenceResult:
    """Result of :func:`solve_reference`.

    Attributes:
        x: best decision vector ``(2(Q+1),)``, radii in m, rotations wrapped to [−π, π].
        cost: global cost F(x).
        gdop_m: network GDOP of x in metres.
        evaluations: cost evaluations (grid, starts and local solves; a gradient counts one).
        status: a :class:`ReferenceStatus` (:data:`SUCCESS`, :data:`ITERATION_LIMIT` or
            :data:`NO_FINITE_START`).
        message: status in words, with the number of starts.
        starts: number of local solves run.
        start_costs: end cost of every local solve, ascending.
        symmetric: whether the common rotation was fixed (no transit term).
    """

    x: np.ndarray
    cost: float
    gdop_m: float
    evaluations: int
    status: int
    message: str
    starts: int
    start_costs: tuple[float, ...] = field(default=())
    symmetric: bool = False

    @property
    def success(self) -> bool:
        return ReferenceStatus(self.status).success


class _Counted:
    """Cost and gradient in the reduced, scaled variables z, counting evaluations."""

    def __init__(self, problem: Any, anchor_rad: float, symmetric: bool) -> None:
        cs = problem.formation.constraint_set()
        self.problem = problem
        self.lo = np.asarray(cs.rho_lo, float)
        self.hi = np.asarray(cs.rho_hi, float)
        self.span = np.maximum(self.hi - self.lo, 0.0)
        self.layers = len(self.lo)
        self.symmetric = symmetric
        self.anchor = anchor_rad
        self.evaluations = 0
        # indices of x's rotations that are free
        self.free_phi = list(range(1 if symmetric else 0, self.layers))
        self.dim = self.layers + len(self.free_phi)

    def to_x(self, z: np.ndarray) -> np.ndarray:
        x = np.empty(2 * self.layers)
        x[0::2] = self.lo + self.span * np.clip(z[: self.layers], 0.0, 1.0)
        x[1::2] = self.anchor
        x[2 * np.array(self.free_phi, dtype=int) + 1] = z[self.layers :]
        return x

    def to_z(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        rho = x[0::2]
        safe = np.where(self.span > 0.0, self.span, 1.0)
        z_rho = np.where(self.span > 0.0, (rho - self.lo) / safe, 0.0)
        phi = x[1::2].copy()
        if self.symmetric:
            phi = phi - phi[0] + self.anchor
        return np.concatenate([np.clip(z_rho, 0.0, 1.0), phi[self.free_phi]])

    def cost(self, z: np.ndarray) -> float:
        self.evaluations += 1
        c = float(self.problem.global_cost(self.to_x(z)))
        return c if math.isfinite(c) else math.inf

    def cost_and_grad(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        x = self.to_x(z)
        self.evaluations += 1
        c, g = self.problem.global_cost_and_gradient(x)
        c, g = float(c), np.asarray(g, float)
        if not (math.isfinite(c) and np.all(np.isfinite(g))):
            return 1e300, np.zeros(self.dim)
        gz = np.concatenate([g[0::2] * self.span, g[2 * np.array(self.free_phi, dtype=int) + 1]])
        return c, gz


def _grid(counted: _Counted, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Full grid over the scaled box; returns (points ``(M, k)``, costs ``(M,)``)."""
    axes: list[np.ndarray] = [np.linspace(0.0, 1.0, points) for _ in range(counted.layers)]
    axes += [np.linspace(-math.pi, math.pi, 2 * points, endpoint=False) for _ in counted.free_phi]
    z = np.array(list(itertools.product(*axes)), float)
    costs = np.array([counted.cost(p) for p in z])
    return z, costs


def _scan_1d(counted: _Counted, points: int) -> tuple[np.ndarray, float]:
    """Dense scan of the single scaled radius, then a bounded refinement of the best cell."""
    grid = np.linspace(0.0, 1.0, points)
    costs = np.array([counted.cost(np.array([g])) for g in grid])
    k = int(np.argmin(costs))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, points - 1)]
    best_z, best_c = np.array([grid[k]]), float(costs[k])
    if b > a:
        res = minimize_scalar(
            lambda s: counted.cost(np.array([s])),
            bounds=(a, b),
            method="bounded",
            options={"xatol": 1e-12},
        )
        if float(res.fun) < best_c:
            best_z, best_c = np.array([float(res.x)]), float(res.fun)
    return best_z, best_c


def solve_reference(
    problem: Any,
    /,
    *,
    seed: int = 0,
    starts: int = 16,
    x0: Sequence[np.ndarray] | np.ndarray | None = None,
    anchor_rad: float | None = None,
    grid_points: int = 13,
    grid_max_dim: int = 3,
    grid_starts: int = 8,
    scan_points: int = 4001,
    gtol: float = 1e-10,
    ftol: float = 1e-15,
    max_iterations: int = 2000,
) -> ReferenceResult:
    """Centralised global minimum of ``problem.global_cost`` over X (see the module doc).

    Args:
        problem: a :class:`planner.core.objectives.Problem` (or anything with the same methods).
        seed: seed of the Sobol scrambling (results are reproducible for a given seed).
        starts: number of quasi-random starts in addition to the grid and corner starts.
        x0: extra starting decision vector(s) ``(2(Q+1),)``.
        anchor_rad: value of the fixed common rotation φ_0 when μ = 0; default the φ_0 of
            the first ``x0``, else 0.
        grid_points, grid_max_dim, grid_starts: the exhaustive grid (see the module doc).
        scan_points: grid size of the exact 1-D scan.
        gtol, ftol, max_iterations: L-BFGS-B options.
    """
    extra = [] if x0 is None else [np.asarray(v, float) for v in np.atleast_2d(x0)]
    symmetric = float(getattr(problem, "transit_weight", 0.0) or 0.0) == 0.0
    if anchor_rad is None:
        anchor_rad = float(wrap_angle(extra[0][1])) if extra else 0.0
    counted = _Counted(problem, float(anchor_rad), symmetric)

    if counted.dim == 1:
        z, c = _scan_1d(counted, scan_points)
        x = counted.to_x(z)
        status = SUCCESS if math.isfinite(c) else NO_FINITE_START
        return _result(problem, x, c, counted, status, 1, (c,))

    candidates = _candidates(counted, extra, seed, starts, grid_points, grid_max_dim, grid_starts)
    opts = {"maxiter": max_iterations, "gtol": gtol, "ftol": ftol}
    ends = _local_solves(counted, candidates, opts)
    if not ends:
        x = counted.to_x(candidates[0])
        return _result(problem, x, math.inf, counted, NO_FINITE_START, 0, ())
    ends.sort(key=lambda e: e[0])
    best_c, best_z, ok = ends[0]
    polish = _lbfgsb(counted, best_z, opts)
    if float(polish.fun) <= best_c:
        best_c, best_z, ok = float(polish.fun), np.asarray(polish.x, float), polish.status != 1
    x = counted.to_x(best_z)
    status = SUCCESS if ok else ITERATION_LIMIT
    return _result(problem, x, best_c, counted, status, len(ends), tuple(e[0] for e in ends))


def _candidates(
    counted: _Counted,
    extra: list[np.ndarray],
    seed: int,
    starts: int,
    grid_points: int,
    grid_max_dim: int,
    grid_starts: int,
) -> list[np.ndarray]:
    """Starting points in z: best grid points, the two corners, Sobol points, ``extra``."""
    candidates: list[np.ndarray] = []
    if counted.dim <= grid_max_dim:
        zg, cg = _grid(counted, grid_points)
        order = np.argsort(cg)
        candidates += [zg[i] for i in order[:grid_starts] if math.isfinite(cg[i])]
    for corner in (0.0, 1.0):
        z = np.zeros(counted.dim)
        z[: counted.layers] = corner
        # spread the relative rotations evenly so the corner start is not degenerate
        z[counted.layers :] = np.linspace(0.0, math.pi, len(counted.free_phi), endpoint=False)
        candidates.append(z)
    if starts > 0:
        sob = qmc.Sobol(counted.dim, scramble=True, seed=seed)
        pts = sob.random(1 << max(0, math.ceil(math.log2(starts))))[:starts]
        pts[:, counted.layers :] = (pts[:, counted.layers :] * 2.0 - 1.0) * math.pi
        candidates += list(pts)
    return candidates + [counted.to_z(v) for v in extra]


def _lbfgsb(counted: _Counted, z0: np.ndarray, opts: dict[str, float]) -> Any:
    """One L-BFGS-B solve from ``z0`` (radii in [0, 1], rotations free)."""
    bounds = [(0.0, 1.0)] * counted.layers + [(None, None)] * len(counted.free_phi)
    return minimize(
        counted.cost_and_grad, z0, jac=True, method="L-BFGS-B", bounds=bounds, options=opts
    )


def _local_solves(
    counted: _Counted, candidates: list[np.ndarray], opts: dict[str, float]
) -> list[tuple[float, np.ndarray, bool]]:
    """(end cost, end z, tolerance met) of a local solve from every finite candidate."""
    ends: list[tuple[float, np.ndarray, bool]] = []
    for z0 in candidates:
        if not math.isfinite(counted.cost(z0)):
            continue
        res = _lbfgsb(counted, z0, opts)
        ends.append((float(res.fun), np.asarray(res.x, float), bool(res.status != 1)))
    return ends


def _result(
    problem: Any,
    x: np.ndarray,
    cost: float,
    counted: _Counted,
    status: ReferenceStatus,
    n_starts: int,
    start_costs: tuple[float, ...],
) -> ReferenceResult:
    x = np.asarray(x, float).copy()
    x[1::2] = wrap_angle(x[1::2])
    cost = float(problem.global_cost(x)) if math.isfinite(cost) else cost
    gdop = float(problem.gdop_m(x)) if math.isfinite(cost) else math.inf
    return ReferenceResult(
        x=x,
        cost=cost,
        gdop_m=gdop,
        evaluations=counted.evaluations,
        status=status,
        message=f"{status.message} ({n_starts} local solves)",
        starts=n_starts,
        start_costs=tuple(sorted(start_costs)),
        symmetric=counted.symmetric,
    )


def brute_force(
    cost: Callable[[np.ndarray], float],
    lower: np.ndarray,
    upper: np.ndarray,
    /,
    *,
    samples: int = 20000,
    seed: int = 0,
) -> tuple[np.ndarray, float]:
    """Best of ``samples`` uniform random points of the box [lower, upper] (for validation)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    pts = lo + (hi - lo) * rng.random((samples, len(lo)))
    costs = np.array([cost(p) for p in pts])
    k = int(np.argmin(costs))
    return pts[k], float(costs[k])
