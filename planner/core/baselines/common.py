"""What the population methods (PSO, mayfly) share: box, budget, stopper, first population.

The termination rule (checked after each iteration t with best cost b_t):

- ``TARGET_REACHED`` if b_t ≤ ``target_cost``;
- ``CONVERGED`` if b_{t−P} − b_t ≤ ftol · max(|b_t|, 1e-300) with P = ``patience``;
- ``MAX_EVALUATIONS`` once ``max_evaluations`` cost evaluations are spent;
- ``MAX_ITERATIONS`` after ``max_iterations`` iterations.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.core.status import Status

Projection = Callable[[np.ndarray], np.ndarray]


class SwarmStatus(Status):
    """Status codes of :class:`SwarmResult`."""

    CONVERGED = 0, "converged: best cost stalled within ftol for `patience` iterations", True
    """The best cost improved by less than ftol (relative) over ``patience`` iterations."""
    TARGET_REACHED = 1, "target cost reached", True
    MAX_ITERATIONS = 2, "iteration limit reached", False
    MAX_EVALUATIONS = 3, "evaluation budget spent", False


CONVERGED = SwarmStatus.CONVERGED
TARGET_REACHED = SwarmStatus.TARGET_REACHED
MAX_ITERATIONS = SwarmStatus.MAX_ITERATIONS
MAX_EVALUATIONS = SwarmStatus.MAX_EVALUATIONS
MESSAGES = {s: s.message for s in SwarmStatus}


@dataclass(frozen=True)
class SwarmResult:
    """Result of a population method (:func:`planner.core.baselines.pso.minimize_pso`,
    :func:`planner.core.baselines.mayfly.minimize_mayfly`).

    Attributes:
        x: best point found ``(d,)``.
        cost: its cost.
        evaluations: cost evaluations spent.
        iterations: iterations run.
        status: a :class:`SwarmStatus` (:data:`CONVERGED`, :data:`TARGET_REACHED`,
            :data:`MAX_ITERATIONS`, :data:`MAX_EVALUATIONS`).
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
        return SwarmStatus(self.status).success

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


def problem_box(problem: Any) -> tuple[Box, Projection]:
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


class Budget:
    """Counts cost evaluations and keeps the best point seen (non-finite costs count as +inf)."""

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

    def evaluate(self, points: np.ndarray) -> np.ndarray:
        """Costs of the rows of ``points`` ``(n, d)`` in order ``(n,)``."""
        return np.array([self(p) for p in points])


@dataclass(frozen=True)
class Stopping:
    """The termination options of the module doc."""

    max_iterations: int
    max_evaluations: int | None
    ftol: float
    patience: int
    target_cost: float | None

    def __post_init__(self) -> None:
        if self.max_iterations < 0 or self.patience < 1:
            raise ValueError("max_iterations must be ≥ 0 and patience ≥ 1")


class Stopper:
    """Applies :class:`Stopping` after each iteration and records the best-cost trace."""

    def __init__(self, rule: Stopping) -> None:
        self.rule = rule
        self.trace: list[float] = []
        self.evals: list[int] = []

    def record(self, best: float, evaluations: int) -> SwarmStatus | None:
        """Record an iteration's best; return a status code if the run must stop."""
        rule = self.rule
        self.trace.append(best)
        self.evals.append(evaluations)
        t = len(self.trace) - 1
        if rule.target_cost is not None and best <= rule.target_cost:
            return TARGET_REACHED
        if t >= rule.patience:
            past = self.trace[t - rule.patience]
            if past - best <= rule.ftol * max(abs(best), 1e-300):
                return CONVERGED
        if rule.max_evaluations is not None and evaluations >= rule.max_evaluations:
            return MAX_EVALUATIONS
        if t >= rule.max_iterations:
            return MAX_ITERATIONS
        return None

    def result(self, budget: Budget, status: SwarmStatus) -> SwarmResult:
        assert budget.best_x is not None
        return SwarmResult(
            x=budget.best_x,
            cost=budget.best_cost,
            evaluations=budget.evaluations,
            iterations=len(self.trace) - 1,
            status=status,
            message=status.message,
            trace=np.array(self.trace),
            evaluations_trace=np.array(self.evals),
        )


@dataclass
class Start:
    """A population method's first moment: generator, projection, budget, stopper, population.

    ``population`` ``(n, d)`` is ``n`` uniform points of the box (drawn first from
    ``rng``), the first ones replaced by ``x0``, all projected; none is evaluated yet.
    """

    rng: np.random.Generator
    project: Projection
    budget: Budget
    stopper: Stopper
    population: np.ndarray


def start(
    fun: Callable[[np.ndarray], float],
    box: Box,
    n: int,
    *,
    project: Projection | None,
    x0: np.ndarray | Sequence[np.ndarray] | None,
    seed: int,
    stopping: Stopping,
) -> Start:
    """The prologue of :func:`minimize_pso` and :func:`minimize_mayfly` (see :class:`Start`)."""
    rng = np.random.default_rng(seed)
    proj = project or box.clip
    pop = box.sample(rng, n)
    if x0 is not None:
        seeds = np.atleast_2d(np.asarray(x0, float))[:n]
        pop[: len(seeds)] = seeds
    return Start(rng, proj, Budget(fun), Stopper(stopping), np.array([proj(p) for p in pop]))
