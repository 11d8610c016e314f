"""Re-plans after members are lost: every shipped scenario without one (or two) of its UAVs.

The cases of ``tests/test_dsspa_reduced.py`` (a seeded sample) and of the ``reduced``
section of ``benchmarks/dsspa.py`` (all of them). A case is (scenario, lost UAVs,
objective, link loss); :func:`run_case` re-plans it with warnings as errors and measures the
committed plan against the centralised reference of the reduced problem.
"""

from __future__ import annotations

import itertools
import math
import random
import warnings
from dataclasses import dataclass
from pathlib import Path

from planner.assemble import without_uavs
from planner.core.baselines.reference import solve_reference
from planner.core.formation import paper_optimum
from planner.runtime.simulate import run_scenario
from planner.scenario import Scenario, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
SHIPPED = (
    "paper-exp1",
    "paper-exp2",
    "paper-exp3",
    "altitude-exp1",
    "altitude-exp2",
    "altitude-exp3",
)
OBJECTIVES = ("paper", "crlb")
LOSSES = (0.0, 0.3)
PAIRS_PER_SCENARIO = 2
"""Lost pairs per scenario, drawn with a fixed seed (where the smallest layer has three
UAVs, one pair is from it: a layer of one is left)."""


@dataclass(frozen=True)
class Case:
    scenario: str
    lost: tuple[int, ...]
    objective: str
    loss: float

    @property
    def id(self) -> str:
        lost = "+".join(str(u) for u in self.lost)
        return f"{self.scenario}-lost{lost}-{self.objective}-loss{self.loss:g}"


@dataclass(frozen=True)
class Outcome:
    """What a re-plan committed: ``gdop_ratio`` the plan's network GDOP over the
    reference's, ``cost_ratio`` its global cost over the reference's (the objective's own
    measure: ``paper`` does not set the relative rotations of its layers, so its network
    GDOP need not match the reference's), rounds run, whether it committed."""

    committed: bool
    message: str
    gdop_ratio: float
    cost_ratio: float
    rounds: int


def _scenario(name: str) -> Scenario:
    return load_scenario(SCENARIOS / f"{name}.toml")


def lost_sets(
    name: str, *, pairs: int = PAIRS_PER_SCENARIO, seed: int = 9
) -> list[tuple[int, ...]]:
    """Every single UAV of ``name`` and ``pairs`` pairs drawn with ``seed`` (a pair from
    the smallest layer first, when it has three UAVs: it leaves a layer of one)."""
    sc = _scenario(name)
    ids = sorted(sc.uav_ids)
    out: list[tuple[int, ...]] = [(u,) for u in ids]
    rng = random.Random(f"{name}-{seed}")
    layers = sorted((tuple(sorted(spec.uav_ids or ())) for spec in sc.layers), key=len)
    chosen: list[tuple[int, ...]] = []
    if layers and len(layers[0]) == 3:
        chosen.append(tuple(sorted(rng.sample(layers[0], 2))))
    every = [p for p in itertools.combinations(ids, 2) if p not in chosen]
    chosen += sorted(rng.sample(every, max(0, pairs - len(chosen))))
    return out + chosen[:pairs]


def all_cases(*, pairs: int = PAIRS_PER_SCENARIO) -> list[Case]:
    """Every shipped scenario × lost set × objective × link loss."""
    return [
        Case(name, lost, objective, loss)
        for name in SHIPPED
        for lost in lost_sets(name, pairs=pairs)
        for objective in OBJECTIVES
        for loss in LOSSES
    ]


_REFERENCE: dict[tuple[str, tuple[int, ...], str], tuple[float, float]] = {}


def reference(case: Case, problem) -> tuple[float, float]:
    """(network GDOP, cost) of the centralised reference of the case's reduced problem
    (cached: the link loss does not change the problem): ``solve_reference`` as in
    ``tests/test_dsspa_optimum.py``; for ``paper`` without a transit term the closed form
    (every ring at ρ_lo, :func:`planner.core.formation.paper_optimum`), which is exact and
    costs nothing."""
    key = (case.scenario, case.lost, case.objective)
    if key not in _REFERENCE:
        if problem.objective == "paper" and problem.transit_weight == 0.0:
            x = paper_optimum(problem.formation, problem.current_by_id)
            _REFERENCE[key] = (problem.gdop_m(x), problem.global_cost(x))
        else:
            ref = solve_reference(problem, seed=0)
            _REFERENCE[key] = (ref.gdop_m, ref.cost)
    return _REFERENCE[key]


def run_case(case: Case, *, seed: int = 1) -> Outcome:
    """Re-plan ``case`` with every warning an error (a RuntimeWarning of the numerics
    raises out of here)."""
    sc = without_uavs(_scenario(case.scenario), case.lost)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = run_scenario(
            sc, objective=case.objective, link_loss=case.loss, seed=seed, record=False
        )
        r = run.result
        if not r.converged or r.x is None:
            return Outcome(False, r.message, math.inf, math.inf, r.rounds)
        gdop, cost = reference(case, run.problem)
        return Outcome(
            True,
            r.message,
            run.problem.gdop_m(r.x) / gdop,
            run.problem.global_cost(r.x) / cost,
            r.rounds,
        )
