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
so that β = 2 keeps its meaning whatever the units. Termination follows
:mod:`planner.core.baselines.pso`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from planner.core.baselines.pso import Box, SwarmResult, _Budget, _initial, _Stopper, problem_box


def minimize_mayfly(
    fun: Callable[[np.ndarray], float],
    box: Box,
    /,
    *,
    project: Callable[[np.ndarray], np.ndarray] | None = None,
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
    span = np.where(box.span > 0, box.span, 1.0)
    vmax = velocity_clamp * box.span

    def norm_dist2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.sum((box.diff(a, b) / span) ** 2, axis=-1)

    def evaluate(pop: np.ndarray) -> np.ndarray:
        return np.array([budget(p) for p in pop])

    males = np.array([proj(p) for p in _initial(box, rng, population, x0)])
    females = np.array([proj(p) for p in box.sample(rng, population)])
    vm = np.zeros((population, d))
    vf = np.zeros((population, d))
    cm, cf = evaluate(males), evaluate(females)
    pbest, pcost = males.copy(), cm.copy()
    g, dnc, fl = gravity, dance, flight
    status = stop.record(budget.best_cost, budget.evaluations)
    while status is None:
        gbest, gcost = budget.best_x, budget.best_cost
        assert gbest is not None
        # females
        u = rng.random((population, d)) * 2.0 - 1.0
        attract = (
            a3 * np.exp(-beta * norm_dist2(males, females))[:, None] * box.diff(males, females)
        )
        worse = (cf > cm)[:, None]
        vf = np.where(worse, g * vf + attract, g * vf + fl * u * box.span)
        vf = np.clip(vf, -vmax, vmax)
        females = np.array([proj(p) for p in females + vf])
        cf = evaluate(females)
        # males
        u = rng.random((population, d)) * 2.0 - 1.0
        to_p = a1 * np.exp(-beta * norm_dist2(pbest, males))[:, None] * box.diff(pbest, males)
        to_g = a2 * np.exp(-beta * norm_dist2(gbest, males))[:, None] * box.diff(gbest, males)
        dancing = (cm <= gcost)[:, None]
        vm = np.where(dancing, g * vm + dnc * u * box.span, g * vm + to_p + to_g)
        vm = np.clip(vm, -vmax, vmax)
        males = np.array([proj(p) for p in males + vm])
        cm = evaluate(males)
        better = cm < pcost
        pbest[better], pcost[better] = males[better], cm[better]
        # rank both populations and mate
        om, of = np.argsort(cm, kind="stable"), np.argsort(cf, kind="stable")
        males, vm, cm, pbest, pcost = males[om], vm[om], cm[om], pbest[om], pcost[om]
        females, vf, cf = females[of], vf[of], cf[of]
        pairs = min(offspring // 2, population)
        kids = []
        for k in range(pairs):
            lam = rng.random(d)
            diff = box.diff(females[k], males[k])
            kids.append(proj(males[k] + (1.0 - lam) * diff))  # L x + (1 − L) y
            kids.append(proj(males[k] + lam * diff))  # L y + (1 − L) x
        if kids:
            kid_arr = np.array(kids)
            n_genes = max(1, int(np.ceil(mutation_rate * d)))
            for _ in range(mutants):
                k = int(rng.integers(len(kid_arr)))
                genes = rng.choice(d, size=n_genes, replace=False)
                mutant = kid_arr[k].copy()
                mutant[genes] += 0.1 * box.span[genes] * rng.standard_normal(n_genes)
                kid_arr = np.vstack([kid_arr, proj(mutant)])
            ck = evaluate(kid_arr)
            half = len(kid_arr) // 2
            # offspring join the populations; each keeps its best `population` members
            males, cm, vm, pbest, pcost = _merge(
                males, cm, vm, pbest, pcost, kid_arr[:half], ck[:half], population
            )
            females, cf, vf, _, _ = _merge(
                females, cf, vf, females, cf, kid_arr[half:], ck[half:], population
            )
        dnc *= dance_damp
        fl *= flight_damp
        g *= gravity_damp
        status = stop.record(budget.best_cost, budget.evaluations)
    return stop.result(budget, status)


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
