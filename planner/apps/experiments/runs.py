"""The runs: DSSPA (in process), PSO, MA, the centralised reference and the paper's
formation on one (experiment, objective, σ), and every case of an experiment."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner.apps.experiments.cases import (
    ACCURACY,
    DEFAULT_SCENARIOS,
    EXPERIMENTS,
    LINK_LOSS,
    OBJECTIVES,
    SIGMAS,
    Effort,
    effort,
)
from planner.assemble import build_problem
from planner.core import formation as fm
from planner.core.baselines.mayfly import solve_mayfly
from planner.core.baselines.pso import SwarmResult, solve_pso
from planner.core.baselines.reference import solve_reference
from planner.core.objectives import Problem
from planner.runtime.simulate import SimulationResult, Traces, run_scenario
from planner.scenario import Scenario, load_scenario


@dataclass(frozen=True)
class MethodRun:
    """One method on one (experiment, objective, σ).

    Attributes:
        method: ``"DSSPA"``, ``"PSO"``, ``"MA"``, ``"reference"`` or ``"paper formation"``.
        cost: global cost F(x) (m, or m plus the transit term).
        gdop_m, bound_m: network GDOP of x and the physical bound at its ranges (m).
        iterations: rounds (DSSPA: to commit) or iterations run.
        evaluations: cost evaluations (DSSPA: local f_i evaluations, N per round).
        wall_s: wall time of the run (DSSPA: the run without traces).
        status: the method's status message.
        trace: global cost per iteration (DSSPA: the worst node's copy, true target).
        to_accuracy: (iteration, evaluations) at which F first came within
            :data:`ACCURACY` of the reference, or None.
    """

    method: str
    cost: float
    gdop_m: float
    bound_m: float
    iterations: int
    evaluations: int
    wall_s: float
    status: str
    x: np.ndarray | None = None
    trace: np.ndarray = field(default_factory=lambda: np.zeros(0))
    evaluations_trace: np.ndarray = field(default_factory=lambda: np.zeros(0))
    to_accuracy: tuple[int, int] | None = None


@dataclass(frozen=True)
class Case:
    """All methods on one (objective, σ) of an experiment, with DSSPA's traces."""

    objective: str
    sigma_rad: float
    runs: dict[str, MethodRun]
    traces: Traces | None
    committed_identical: bool
    rounds_all_converged: int
    lossy: MethodRun | None = None
    """DSSPA under :data:`LINK_LOSS` independent, asymmetric link loss (``crlb`` only)."""


@dataclass(frozen=True)
class ExperimentResult:
    number: int
    scenario: str
    layer_sizes: tuple[int, ...]
    layer_of: dict[int, int]
    cases: dict[tuple[str, float], Case]
    layer_offsets_m: tuple[float, ...] = ()
    rho_hi_m: tuple[float, ...] = ()

    @property
    def n_uavs(self) -> int:
        return sum(self.layer_sizes)


def _first_within(trace: np.ndarray, target: float) -> int | None:
    hit = np.nonzero(np.asarray(trace) <= target)[0]
    return int(hit[0]) if len(hit) else None


def _at(problem: Problem, name: str, x: np.ndarray, **fields: Any) -> MethodRun:
    """A :class:`MethodRun` of ``x``: its global cost, network GDOP and bound."""
    cost, gdop, bound = problem.global_cost(x), problem.gdop_m(x), problem.gdop_bound_m(x)
    return MethodRun(name, cost, gdop, bound, x=x, **fields)


def _swarm_run(name: str, res: SwarmResult, problem: Problem, ref_cost: float, wall: float):
    k = _first_within(res.trace, ref_cost * (1.0 + ACCURACY[problem.objective]))
    x = res.x
    return MethodRun(
        method=name,
        cost=res.cost,
        gdop_m=problem.gdop_m(x),
        bound_m=problem.gdop_bound_m(x),
        iterations=res.iterations,
        evaluations=res.evaluations,
        wall_s=wall,
        status=res.message,
        x=x,
        trace=res.trace,
        evaluations_trace=res.evaluations_trace,
        to_accuracy=None if k is None else (k, int(res.evaluations_trace[k])),
    )


def _fixed_runs(problem: Problem, work: Effort, seed: int) -> dict[str, MethodRun]:
    """The centralised reference and the paper's closed-form formation."""
    t0 = time.perf_counter()
    ref = solve_reference(problem, seed=seed, x0=problem.x_init, starts=work.reference_starts)
    wall = time.perf_counter() - t0
    reference = MethodRun(
        "reference",
        ref.cost,
        ref.gdop_m,
        problem.gdop_bound_m(ref.x),
        ref.starts,
        ref.evaluations,
        wall,
        ref.message,
        x=ref.x,
    )
    paper_x = fm.paper_optimum(problem.formation, problem.current_by_id)
    paper = _at(
        problem,
        "paper formation",
        paper_x,
        iterations=0,
        evaluations=0,
        wall_s=0.0,
        status="closed form (every ring at ρ_lo)",
    )
    return {"reference": reference, "paper formation": paper}


def _dsspa_run(
    name: str, problem: Problem, res: SimulationResult, wall: float, **fields: Any
) -> MethodRun:
    """DSSPA's plan (the committed one, else the first survivor's copy) as a run."""
    x = res.x if res.x is not None else res.states[res.alive[0]].x
    n = problem.n_uavs
    return _at(
        problem,
        name,
        np.asarray(x, float),
        iterations=res.rounds,
        evaluations=res.rounds * n,
        wall_s=wall,
        status=res.message,
        **fields,
    )


def _dsspa(
    scenario: Scenario, problem: Problem, sigma_rad: float, work: Effort, ref_cost: float
) -> tuple[MethodRun, SimulationResult, bool]:
    """DSSPA timed without traces, then again with them: (run, traced result, identical)."""
    objective = problem.objective
    options = {"objective": objective, "sigma_rad": sigma_rad, "max_rounds": work.max_rounds}
    options["start"] = "current"  # the paper's start: the UAVs' formation
    t0 = time.perf_counter()
    timed = run_scenario(scenario, **options, record=False)
    wall = time.perf_counter() - t0
    res = run_scenario(scenario, **options, record=True).result
    tr = res.traces
    assert tr is not None
    worst = np.nanmax(tr.global_cost, axis=1)
    k = _first_within(worst, ref_cost * (1.0 + ACCURACY[objective]))
    n = problem.n_uavs
    run = _dsspa_run(
        "DSSPA",
        problem,
        res,
        wall,
        trace=worst,
        evaluations_trace=np.arange(1, len(worst) + 1) * n,
        to_accuracy=None if k is None else (k + 1, (k + 1) * n),
    )
    identical = res.converged and timed.result.converged and res.plan == timed.result.plan
    return run, res, bool(identical)


def _lossy(scenario: Scenario, problem: Problem, sigma_rad: float, work: Effort) -> MethodRun:
    """DSSPA under :data:`LINK_LOSS` link loss, timed."""
    t0 = time.perf_counter()
    res = run_scenario(
        scenario,
        objective=problem.objective,
        sigma_rad=sigma_rad,
        max_rounds=work.max_rounds,
        link_loss=LINK_LOSS,
        record=False,
        start="current",
    ).result
    name = f"DSSPA, {100 * LINK_LOSS:.0f} % link loss"
    return _dsspa_run(name, problem, res, time.perf_counter() - t0)


def run_case(
    scenario: Scenario,
    objective: str,
    sigma_rad: float,
    *,
    quick: bool = False,
    seed: int = 0,
) -> Case:
    """Run DSSPA, PSO, MA, the reference and the paper formation on one (objective, σ)."""
    problem = build_problem(scenario, objective=objective, sigma_rad=sigma_rad)
    work = effort(quick)
    runs = _fixed_runs(problem, work, seed)
    ref_cost = runs["reference"].cost
    runs["DSSPA"], res, identical = _dsspa(scenario, problem, sigma_rad, work, ref_cost)
    for name, solver in (("PSO", solve_pso), ("MA", solve_mayfly)):
        t0 = time.perf_counter()
        sres = solver(problem, seed=seed, max_iterations=work.iterations, x0=problem.x_init)
        runs[name] = _swarm_run(name, sres, problem, ref_cost, time.perf_counter() - t0)
    lossy = _lossy(scenario, problem, sigma_rad, work) if objective == "crlb" else None
    return Case(objective, sigma_rad, runs, res.traces, identical, res.all_converged, lossy)


def run_experiment(
    number: int,
    *,
    scenario_dir: Path = DEFAULT_SCENARIOS,
    sigmas: Sequence[float] = SIGMAS,
    objectives: Sequence[str] = OBJECTIVES,
    quick: bool = False,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> ExperimentResult:
    """Every (objective, σ) case of experiment ``number`` (1, 2 or 3)."""
    name = EXPERIMENTS[number]
    scenario = load_scenario(Path(scenario_dir) / f"{name}.toml")
    problem = build_problem(scenario)
    layers = problem.formation.layers
    layer_of = {uid: layer.index for layer in layers for uid in layer.uav_ids}
    cases: dict[tuple[str, float], Case] = {}
    for objective in objectives:
        for sigma in sigmas:
            if progress is not None:
                progress(f"experiment {number}: {objective} objective, σ = {sigma:g} rad")
            cases[(objective, sigma)] = run_case(scenario, objective, sigma, quick=quick, seed=seed)
    return ExperimentResult(
        number,
        name,
        tuple(lay.size for lay in layers),
        layer_of,
        cases,
        tuple(lay.offset_m for lay in layers),
        tuple(lay.rho_hi_m for lay in layers),
    )
