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

Termination (target cost, stall within ftol over ``patience`` iterations, evaluation
budget, iteration limit), the box, the budget and the first population are shared with
the mayfly algorithm: :mod:`planner.core.baselines.common` gives the rule as a formula.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from planner.core.baselines.common import (
    CONVERGED,
    MAX_EVALUATIONS,
    MAX_ITERATIONS,
    MESSAGES,
    TARGET_REACHED,
    Box,
    Projection,
    Stopping,
    SwarmResult,
    SwarmStatus,
    problem_box,
    start,
)

__all__ = [
    "CONVERGED",
    "MAX_EVALUATIONS",
    "MAX_ITERATIONS",
    "MESSAGES",
    "TARGET_REACHED",
    "Box",
    "SwarmResult",
    "SwarmStatus",
    "minimize_pso",
    "problem_box",
    "solve_pso",
]


def minimize_pso(
    fun: Callable[[np.ndarray], float],
    box: Box,
    /,
    *,
    project: Projection | None = None,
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
    stopping = Stopping(max_iterations, max_evaluations, ftol, patience, target_cost)
    run = start(fun, box, swarm_size, project=project, x0=x0, seed=seed, stopping=stopping)
    rng, proj, budget, stop = run.rng, run.project, run.budget, run.stopper
    d = len(box.lower)
    vmax = velocity_clamp * box.span
    x = run.population
    v = (rng.random((swarm_size, d)) * 2.0 - 1.0) * vmax
    cost = budget.evaluate(x)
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
