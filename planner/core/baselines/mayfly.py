"""Centralised mayfly algorithm (MA; Zervoudakis and Tsafarakis, Comput. Ind. Eng. 145, 2020).

Two populations of equal size, males x_i and females y_i, with velocities. Per iteration:

- Females move toward the male of the same rank if he is better, else fly at random:

      v ← g v + a2 exp(−β r_mf²) (x_i ⊖ y_i)       if f(y_i) > f(x_i)
      v ← g v + fl u,   u ~ U(−1, 1)^d              otherwise

- Males are attracted by their personal best p_i and the global best gb, except males as
  good as the global best, who perform the nuptial dance:

      v ← g v + a1 exp(−β r_p²) (p_i ⊖ x_i) + a2 exp(−β r_g²) (gb ⊖ x_i)
      v ← g v + dance u                              (if f(x_i) ≤ f(gb))

- Velocities are clipped to ±v_max = k_v (upper − lower); positions are projected.
- Mating: the k-th best male and female (k < n_offspring/2) produce two offspring
  L x + (1 − L) y and L y + (1 − L) x (L ~ U(0, 1)^d, zero velocity); ``mutants``
  random offspring get Gaussian mutations of std 0.1 (upper − lower) on a fraction
  ``mutation_rate`` of their coordinates. Half the offspring join the males, half the
  females; each population keeps its best members.
- dance ← dance · dance_damp, fl ← fl · fl_damp, g ← g · g_damp.

Defaults follow the authors' reference code (g = 0.8, a1 = 1, a2 = a3 = 1.5, β = 2,
dance = 5, fl = 1, dance_damp = 0.8, fl_damp = 0.99, v_max = 0.1 span). The distances
r in the attraction terms are measured in box-normalised coordinates ((x − lower) / span),
so that β = 2 keeps its meaning whatever the units. Termination, the budget and the
first population (the males) follow :mod:`planner.core.baselines.common`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.core.baselines.common import (
    Box,
    Budget,
    Projection,
    Stopping,
    SwarmResult,
    problem_box,
    start,
)


@dataclass
class _Flight:
    """The constants of one run's moves (see the module doc)."""

    box: Box
    project: Projection
    budget: Budget
    rng: np.random.Generator
    a1: float
    a2: float
    a3: float
    beta: float
    vmax: np.ndarray

    def dist2(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Squared distance in box-normalised coordinates, over the last axis."""
        span = np.where(self.box.span > 0, self.box.span, 1.0)
        return np.sum((self.box.diff(a, b) / span) ** 2, axis=-1)

    def move(self, pop: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Clip the velocities, move, project and evaluate: (vel, pop, cost)."""
        vel = np.clip(vel, -self.vmax, self.vmax)
        pop = np.array([self.project(p) for p in pop + vel])
        return vel, pop, self.budget.evaluate(pop)


@dataclass
class _Mayflies:
    """Both populations ``(n, d)`` with velocities, costs ``(n,)`` and the males' bests."""

    males: np.ndarray
    vm: np.ndarray
    cm: np.ndarray
    pbest: np.ndarray
    pcost: np.ndarray
    females: np.ndarray
    vf: np.ndarray
    cf: np.ndarray

    @classmethod
    def hatch(cls, males: np.ndarray, females: np.ndarray, budget: Budget) -> _Mayflies:
        """Both populations at rest, evaluated (the males first)."""
        cm, cf = budget.evaluate(males), budget.evaluate(females)
        vm, vf = np.zeros_like(males), np.zeros_like(females)
        return cls(males, vm, cm, males.copy(), cm.copy(), females, vf, cf)

    def fly_females(self, fl: _Flight, g: float, flight: float) -> None:
        """Females move toward the male of their rank if he is better, else at random."""
        n, d = self.females.shape
        u = fl.rng.random((n, d)) * 2.0 - 1.0
        dist2 = fl.dist2(self.males, self.females)
        attract = fl.a3 * np.exp(-fl.beta * dist2)[:, None] * fl.box.diff(self.males, self.females)
        worse = (self.cf > self.cm)[:, None]
        vf = np.where(worse, g * self.vf + attract, g * self.vf + flight * u * fl.box.span)
        self.vf, self.females, self.cf = fl.move(self.females, vf)

    def fly_males(
        self, fl: _Flight, g: float, dance: float, gbest: np.ndarray, gcost: float
    ) -> None:
        """Males move toward their bests and ``gbest`` (the best before this iteration)."""
        n, d = self.males.shape
        u = fl.rng.random((n, d)) * 2.0 - 1.0
        box, x = fl.box, self.males
        to_p = fl.a1 * np.exp(-fl.beta * fl.dist2(self.pbest, x))[:, None] * box.diff(self.pbest, x)
        to_g = fl.a2 * np.exp(-fl.beta * fl.dist2(gbest, x))[:, None] * box.diff(gbest, x)
        dancing = (self.cm <= gcost)[:, None]
        vm = np.where(dancing, g * self.vm + dance * u * box.span, g * self.vm + to_p + to_g)
        self.vm, self.males, self.cm = fl.move(self.males, vm)
        better = self.cm < self.pcost
        self.pbest[better], self.pcost[better] = self.males[better], self.cm[better]

    def rank(self) -> None:
        """Sort both populations by cost (stable)."""
        om, of = np.argsort(self.cm, kind="stable"), np.argsort(self.cf, kind="stable")
        self.males, self.vm, self.cm = self.males[om], self.vm[om], self.cm[om]
        self.pbest, self.pcost = self.pbest[om], self.pcost[om]
        self.females, self.vf, self.cf = self.females[of], self.vf[of], self.cf[of]

    def adopt(self, kids: np.ndarray, kid_cost: np.ndarray) -> None:
        """Half the offspring join the males, half the females; each keeps its best n."""
        n, half = len(self.males), len(kids) // 2
        self.males, self.cm, self.vm, self.pbest, self.pcost = _merge(
            self.males, self.cm, self.vm, self.pbest, self.pcost, kids[:half], kid_cost[:half], n
        )
        self.females, self.cf, self.vf, _, _ = _merge(
            self.females, self.cf, self.vf, self.females, self.cf, kids[half:], kid_cost[half:], n
        )


def _offspring(
    fl: _Flight, flies: _Mayflies, pairs: int, mutants: int, mutation_rate: float
) -> np.ndarray:
    """Crossover of the ``pairs`` best couples, then ``mutants`` mutated copies ``(m, d)``."""
    d = flies.males.shape[1]
    kids = []
    for k in range(pairs):
        lam = fl.rng.random(d)
        diff = fl.box.diff(flies.females[k], flies.males[k])
        kids.append(fl.project(flies.males[k] + (1.0 - lam) * diff))  # L x + (1 − L) y
        kids.append(fl.project(flies.males[k] + lam * diff))  # L y + (1 − L) x
    kid_arr = np.array(kids)
    n_genes = max(1, int(np.ceil(mutation_rate * d)))
    for _ in range(mutants):
        k = int(fl.rng.integers(len(kid_arr)))
        genes = fl.rng.choice(d, size=n_genes, replace=False)
        mutant = kid_arr[k].copy()
        mutant[genes] += 0.1 * fl.box.span[genes] * fl.rng.standard_normal(n_genes)
        kid_arr = np.vstack([kid_arr, fl.project(mutant)])
    return kid_arr


def minimize_mayfly(
    fun: Callable[[np.ndarray], float],
    box: Box,
    /,
    *,
    project: Projection | None = None,
    x0: np.ndarray | Sequence[np.ndarray] | None = None,
    population: int = 20,
    offspring: int = 20,
    mutants: int = 1,
    mutation_rate: float = 0.01,
    max_iterations: int = 500,
    max_evaluations: int | None = None,
    gravity: float = 0.8,
    gravity_damp: float = 1.0,
    a1: float = 1.0,
    a2: float = 1.5,
    a3: float = 1.5,
    beta: float = 2.0,
    dance: float = 5.0,
    dance_damp: float = 0.8,
    flight: float = 1.0,
    flight_damp: float = 0.99,
    velocity_clamp: float = 0.1,
    ftol: float = 1e-10,
    patience: int = 50,
    target_cost: float | None = None,
    seed: int = 0,
) -> SwarmResult:
    """Minimise ``fun`` over ``box`` with the mayfly algorithm (see the module doc).

    ``population`` is the size of each of the two populations; ``x0`` seeds the first
    males. ``dance`` and ``flight`` are in box-normalised units (multiplied by the span).
    """
    if population < 1 or offspring < 0 or offspring % 2:
        raise ValueError("population must be ≥ 1 and offspring an even number ≥ 0")
    stopping = Stopping(max_iterations, max_evaluations, ftol, patience, target_cost)
    run = start(fun, box, population, project=project, x0=x0, seed=seed, stopping=stopping)
    budget = run.budget
    fl = _Flight(box, run.project, budget, run.rng, a1, a2, a3, beta, velocity_clamp * box.span)
    females = np.array([run.project(p) for p in box.sample(run.rng, population)])
    flies = _Mayflies.hatch(run.population, females, budget)
    g, dnc, flt = gravity, dance, flight
    status = run.stopper.record(budget.best_cost, budget.evaluations)
    while status is None:
        gbest, gcost = budget.best_x, budget.best_cost
        assert gbest is not None
        flies.fly_females(fl, g, flt)
        flies.fly_males(fl, g, dnc, gbest, gcost)
        flies.rank()
        pairs = min(offspring // 2, population)
        if pairs:
            kids = _offspring(fl, flies, pairs, mutants, mutation_rate)
            flies.adopt(kids, budget.evaluate(kids))
        dnc *= dance_damp
        flt *= flight_damp
        g *= gravity_damp
        status = run.stopper.record(budget.best_cost, budget.evaluations)
    return run.stopper.result(budget, status)


def _merge(
    pop: np.ndarray,
    cost: np.ndarray,
    vel: np.ndarray,
    pbest: np.ndarray,
    pcost: np.ndarray,
    kids: np.ndarray,
    kid_cost: np.ndarray,
    keep: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    allp = np.vstack([pop, kids])
    allc = np.concatenate([cost, kid_cost])
    allv = np.vstack([vel, np.zeros_like(kids)])
    allpb = np.vstack([pbest, kids])
    allpc = np.concatenate([pcost, kid_cost])
    order = np.argsort(allc, kind="stable")[:keep]
    return allp[order], allc[order], allv[order], allpb[order], allpc[order]


def solve_mayfly(problem: Any, /, *, x0: np.ndarray | None = None, **options: Any) -> SwarmResult:
    """The mayfly algorithm on a planning problem: minimise ``problem.global_cost`` over X.

    ``options`` are those of :func:`minimize_mayfly`.
    """
    box, project = problem_box(problem)
    return minimize_mayfly(problem.global_cost, box, project=project, x0=x0, **options)
