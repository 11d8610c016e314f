"""Centralised particle swarm optimisation (PSO), the paper's first baseline.

Global-best PSO with Clerc–Kennedy constriction coefficients. Particle i has position
x_i, velocity v_i and personal best p_i; g is the swarm's best. Per iteration t:

    v_i ← w v_i + c1 r1 ⊙ (p_i ⊖ x_i) + c2 r2 ⊙ (g ⊖ x_i),   r1, r2 ~ U(0, 1)^d
    v_i ← clip(v_i, −v_max, v_max),                          v_max = k_v (upper − lower)
    x_i ← Ω(x_i + v_i)

with w = 0.7298, c1 = c2 = 1.49618 by default. ⊖ is the difference on the box, taken
modulo the period on periodic coordinates (angles), so a particle near +π is attracted to
a best near −π the short way round. Ω is the projection (``project``; default: clip to
the box, wrap periodic coordinates).

Termination, checked after each iteration t with best cost b_t:

- ``TARGET_REACHED`` if b_t ≤ ``target_cost``;
- ``CONVERGED`` if b_{t−P} − b_t ≤ ftol · max(|b_t|, 1e-300) with P = ``patience``;
- ``MAX_EVALUATIONS`` once ``max_evaluations`` cost evaluations are spent;
- ``MAX_ITERATIONS`` after ``max_iterations`` iterations.

The module also holds what the mayfly algorithm (:mod:`planner.core.baselines.mayfly`)
shares with it:
the result type, the status codes, the box with periodic coordinates and the adapter
that turns a planning problem into a box problem (:func:`problem_box`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

CONVERGED = 0
"""The best cost improved by less than ftol (relative) over ``patience`` iterations."""
TARGET_REACHED = 1
"""The best cost reached ``target_cost``."""
MAX_ITERATIONS = 2
"""The iteration limit was reached."""
MAX_EVALUATIONS = 3
"""The evaluation budget was spent."""

MESSAGES = {
    CONVERGED: "converged: best cost stalled within ftol for `patience` iterations",
    TARGET_REACHED: "target cost reached",
    MAX_ITERATIONS: "iteration limit reached",
    MAX_EVALUATIONS: "evaluation budget spent",
}


@dataclass(frozen=True)
class SwarmResult:
    """Result of a population method (:func:`minimize_pso`,
    :func:`planner.core.baselines.mayfly.minimize_mayfly`).

    Attributes:
        x: best point found ``(d,)``.
        cost: its cost.
        evaluations: cost evaluations spent.
        iterations: iterations run.
        status: one of :data:`CONVERGED`, :data:`TARGET_REACHED`, :data:`MAX_ITERATIONS`,
            :data:`MAX_EVALUATIONS`.
        message: status in words.
        trace: best cost after each iteration ``(iterations + 1,)``; entry 0 is the
            initial population's best.
        evaluations_trace: cumulative evaluations at the same instants ``(iterations + 1,)``.
    """

    x: np.ndarray
    cost: float
    evaluations: int
    iterations: int
    status: int
    message: str
    trace: np.ndarray
    evaluations_trace: np.ndarray

    @property
    def success(self) -> bool:
        return self.status in (CONVERGED, TARGET_REACHED)

    def evaluations_to_reach(self, cost: float) -> int | None:
        """Evaluations spent when the best cost first fell to ``cost`` or below (None: never)."""
        hit = np.nonzero(self.trace <= cost)[0]
        return int(self.evaluations_trace[hit[0]]) if len(hit) else None


@dataclass(frozen=True)
class Box:
    """A box [lower, upper] ⊂ R^d whose ``periodic`` coordinates wrap with period upper − lower."""

    lower: np.ndarray
    upper: np.ndarray
    periodic: np.ndarray

    @classmethod
    def of(
        cls,
        lower: Sequence[float] | np.ndarray,
        upper: Sequence[float] | np.ndarray,
        periodic: Sequence[bool] | np.ndarray | None = None,
    ) -> Box:
        lo, hi = np.asarray(lower, float), np.asarray(upper, float)
        if lo.shape != hi.shape or lo.ndim != 1 or np.any(hi < lo):
            raise ValueError("lower and upper must be 1-D arrays of one length with lower ≤ upper")
        per = np.zeros(len(lo), bool) if periodic is None else np.asarray(periodic, bool)
        if per.shape != lo.shape:
            raise ValueError("periodic must have the length of lower")
        return cls(lo, hi, per)

    @property
    def span(self) -> np.ndarray:
        return self.upper - self.lower

    def diff(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """a ⊖ b: a − b, wrapped to [−period/2, period/2) on periodic coordinates."""
        d = np.asarray(a, float) - np.asarray(b, float)
        if self.periodic.any():
            span = self.span
            wrapped = (d + span / 2.0) % np.where(span > 0, span, 1.0) - span / 2.0
            d = np.where(self.periodic, wrapped, d)
        return d

    def clip(self, x: np.ndarray) -> np.ndarray:
        """Clip to the box; wrap periodic coordinates into [lower, upper)."""
        x = np.asarray(x, float)
        span = np.where(self.span > 0, self.span, 1.0)
        wrapped = self.lower + (x - self.lower) % span
        return np.where(self.periodic, wrapped, np.clip(x, self.lower, self.upper))

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.lower + self.span * rng.random((n, len(self.lower)))


def problem_box(problem: Any) -> tuple[Box, Callable[[np.ndarray], np.ndarray]]:
    """The planning problem's X as a box: radii [ρ_lo, ρ_hi], rotations [−π, π) periodic.

    Returns (box, projection); the projection is the formation's exact Euclidean
    projection ``ConstraintSet.project`` (clip radii, wrap rotations).
    """
    cs = problem.formation.constraint_set()
    layers = len(cs.rho_lo)
    lower = np.empty(2 * layers)
    upper = np.empty(2 * layers)
    lower[0::2], upper[0::2] = cs.rho_lo, cs.rho_hi
    lower[1::2], upper[1::2] = -math.pi, math.pi
    periodic = np.zeros(2 * layers, bool)
    periodic[1::2] = True
    return Box.of(lower, upper, periodic), cs.project


class _Budget:
    """Counts cost evaluations and keeps the best point seen."""

    def __init__(self, fun: Callable[[np.ndarray], float]) -> None:
        self.fun = fun
        self.evaluations = 0
        self.best_x: np.ndarray | None = None
        self.best_cost = math.inf

    def __call__(self, x: np.ndarray) -> float:
        self.evaluations += 1
        c = float(self.fun(x))
        if not math.isfinite(c):
            c = math.inf
        if c < self.best_cost or self.best_x is None:
            self.best_cost, self.best_x = c, np.array(x, float)
        return c


class _Stopper:
    """The termination rule of the module doc, shared by PSO and the mayfly algorithm."""

    def __init__(
        self,
        *,
        max_iterations: int,
        max_evaluations: int | None,
        ftol: float,
        patience: int,
        target_cost: float | None,
    ) -> None:
        if max_iterations < 0 or patience < 1:
            raise ValueError("max_iterations must be ≥ 0 and patience ≥ 1")
        self.max_iterations = max_iterations
        self.max_evaluations = max_evaluations
        self.ftol = ftol
        self.patience = patience
        self.target_cost = target_cost
        self.trace: list[float] = []
        self.evals: list[int] = []

    def record(self, best: float, evaluations: int) -> int | None:
        """Record iteration's best; return a status code if the run must stop."""
        self.trace.append(best)
        self.evals.append(evaluations)
        t = len(self.trace) - 1
        if self.target_cost is not None and best <= self.target_cost:
            return TARGET_REACHED
        if t >= self.patience:
            past = self.trace[t - self.patience]
            if past - best <= self.ftol * max(abs(best), 1e-300):
                return CONVERGED
        if self.max_evaluations is not None and evaluations >= self.max_evaluations:
            return MAX_EVALUATIONS
        if t >= self.max_iterations:
            return MAX_ITERATIONS
        return None

    def result(self, budget: _Budget, status: int) -> SwarmResult:
        assert budget.best_x is not None
        return SwarmResult(
            x=budget.best_x,
            cost=budget.best_cost,
            evaluations=budget.evaluations,
            iterations=len(self.trace) - 1,
            status=status,
            message=MESSAGES[status],
            trace=np.array(self.trace),
            evaluations_trace=np.array(self.evals),
        )


def _initial(
    box: Box, rng: np.random.Generator, n: int, x0: np.ndarray | Sequence[np.ndarray] | None
) -> np.ndarray:
    pop = box.sample(rng, n)
    if x0 is not None:
        seeds = np.atleast_2d(np.asarray(x0, float))[:n]
        pop[: len(seeds)] = seeds
    return pop


def minimize_pso(
    fun: Callable[[np.ndarray], float],
    box: Box,
    /,
    *,
    project: Callable[[np.ndarray], np.ndarray] | None = None,
    x0: np.ndarray | Sequence[np.ndarray] | None = None,
    swarm_size: int = 30,
    max_iterations: int = 500,
    max_evaluations: int | None = None,
    inertia: float = 0.7298,
    cognitive: float = 1.49618,
    social: float = 1.49618,
    velocity_clamp: float = 0.2,
    ftol: float = 1e-10,
    patience: int = 50,
    target_cost: float | None = None,
    seed: int = 0,
) -> SwarmResult:
    """Minimise ``fun`` over ``box`` with global-best PSO (see the module doc).

    Args:
        fun: cost of a point ``(d,)``; non-finite values count as +inf.
        box: the search box (with its periodic coordinates).
        project: projection applied after every move; default ``box.clip``.
        x0: point(s) that replace the first random particles.
        swarm_size: number of particles.
        velocity_clamp: k_v, the velocity limit as a fraction of the box's span.
        seed: seed of the generator (a run is reproducible for a given seed).
    """
    if swarm_size < 1:
        raise ValueError("swarm_size must be ≥ 1")
    rng = np.random.default_rng(seed)
    proj = project or box.clip
    budget = _Budget(fun)
    stop = _Stopper(
        max_iterations=max_iterations,
        max_evaluations=max_evaluations,
        ftol=ftol,
        patience=patience,
        target_cost=target_cost,
    )
    d = len(box.lower)
    vmax = velocity_clamp * box.span
    x = np.array([proj(p) for p in _initial(box, rng, swarm_size, x0)])
    v = (rng.random((swarm_size, d)) * 2.0 - 1.0) * vmax
    cost = np.array([budget(p) for p in x])
    pbest, pcost = x.copy(), cost.copy()
    status = stop.record(budget.best_cost, budget.evaluations)
    while status is None:
        g = pbest[int(np.argmin(pcost))]
        r1, r2 = rng.random((swarm_size, d)), rng.random((swarm_size, d))
        v = inertia * v + cognitive * r1 * box.diff(pbest, x) + social * r2 * box.diff(g, x)
        v = np.clip(v, -vmax, vmax)
        for i in range(swarm_size):
            x[i] = proj(x[i] + v[i])
            cost[i] = budget(x[i])
            if cost[i] < pcost[i]:
                pbest[i], pcost[i] = x[i], cost[i]
            if max_evaluations is not None and budget.evaluations >= max_evaluations:
                break
        status = stop.record(budget.best_cost, budget.evaluations)
    return stop.result(budget, status)


def solve_pso(problem: Any, /, *, x0: np.ndarray | None = None, **options: Any) -> SwarmResult:
    """PSO on a planning problem: minimise ``problem.global_cost`` over X (projected swarm).

    ``options`` are those of :func:`minimize_pso`.
    """
    box, project = problem_box(problem)
    return minimize_pso(problem.global_cost, box, project=project, x0=x0, **options)
