"""From a scenario to what DSSPA runs on: problem, schedule, shared configuration, epoch.

The one place where a validated :class:`~planner.scenario.Scenario` is composed into the
core's objects. ``parallax plan`` (the in-process simulation) and every onboard node build
their epoch here, so that a node and the simulation plan the same problem bit for bit:

- :func:`build_problem`: formation, σ of every UAV, current positions, objective
  (:func:`planner.core.objectives.make_problem`);
- :func:`build_schedule`: the base graph and the seeded link model of ``[comm]``;
- :func:`make_config`: the DSSPA parameters every node shares (the global start, the
  trackers' first totals, the preconditioner and the step, tolerance, the agreement's
  hold, leader and round budget from the graph's diameter);
- :func:`without_uavs`: the scenario of the formation that remains after losses;
- :func:`build_epoch`: all of it for one member set, with the command-line overrides.

Everything here is a pure function of its arguments.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from planner.core import dsspa, graphs
from planner.core import formation as fm
from planner.core.linkmodel import Outage, SeededLinkModel
from planner.core.objectives import Problem, make_problem
from planner.core.start import compute_start
from planner.errors import ScenarioError
from planner.scenario import CommSpec, LayerSpec, Scenario, UavSpec, build_formation

__all__ = [
    "Epoch",
    "Overrides",
    "base_edges",
    "build_epoch",
    "build_formation",
    "build_problem",
    "build_schedule",
    "make_config",
    "retarget",
    "without_uavs",
]


@dataclass(frozen=True)
class Overrides:
    """The choices a command line may override (None: the scenario's).

    Attributes:
        objective: ``paper`` or ``crlb`` (``[objective].name``).
        form: ``exact`` or ``simplified`` (``[objective].form``).
        sigma_rad: one bearing error for every UAV.
        transit_weight: μ (``[objective].transit_weight``).
        link_loss: drop probability per link, direction and round (``[comm]``).
        seed: seed of the link drops and the target-estimate noise (``[dsspa].seed``).
        max_rounds: round limit (``[dsspa].max_rounds``).
        start: ``scan`` (default: the global start) or ``current`` (the UAVs' formation,
            the paper's start) (:mod:`planner.core.start`).
    """

    objective: str | None = None
    form: str | None = None
    sigma_rad: float | None = None
    transit_weight: float | None = None
    link_loss: float | None = None
    seed: int | None = None
    max_rounds: int | None = None
    start: str | None = None


@dataclass(frozen=True)
class Epoch:
    """One planning attempt over a fixed member set (all derived deterministically).

    Attributes:
        number: the epoch's number (0 for the whole formation).
        members: the UAV ids taking part, sorted.
        scenario: the scenario of those members (:func:`without_uavs`).
        problem, schedule, config: what DSSPA runs on.
        max_rounds: the round limit.
    """

    number: int
    members: tuple[int, ...]
    scenario: Scenario
    problem: Problem
    schedule: graphs.Schedule
    config: dsspa.DsspaConfig
    max_rounds: int


def build_problem(
    scenario: Scenario,
    formation: fm.Formation | None = None,
    *,
    objective: str | None = None,
    form: str | None = None,
    transit_weight: float | None = None,
    sigma_rad: float | None = None,
    current_by_id: Mapping[int, np.ndarray] | None = None,
) -> Problem:
    """The :class:`~planner.core.objectives.Problem` of a scenario; keyword arguments
    override the scenario's choices.

    ``sigma_rad`` replaces every UAV's σ; ``current_by_id`` replaces the UAVs' current
    positions (default: the scenario's initial positions).
    """
    formation = build_formation(scenario) if formation is None else formation
    mu = scenario.objective.transit_weight if transit_weight is None else float(transit_weight)
    if sigma_rad is not None and not (sigma_rad > 0.0 and np.isfinite(sigma_rad)):
        raise ValueError(f"sigma_rad must be > 0, got {sigma_rad}")
    sigmas = {
        u.id: (float(sigma_rad) if sigma_rad is not None else u.sigma_rad) for u in scenario.uavs
    }
    return make_problem(
        formation,
        sigmas,
        current_by_id or scenario.initial_positions(),
        error_model=scenario.error_model,
        objective=scenario.objective.name if objective is None else objective,
        form=scenario.objective.form if form is None else form,
        transit_weight=mu,
    )


def base_edges(scenario: Scenario) -> frozenset[tuple[int, int]]:
    """The scenario's undirected base edges; every pair when it has no ``[comm]`` table."""
    if scenario.comm is None:
        ids = sorted(scenario.uav_ids)
        return frozenset((a, b) for i, a in enumerate(ids) for b in ids[i + 1 :])
    return frozenset(scenario.comm.edges)


def build_schedule(
    scenario: Scenario,
    *,
    seed: int | None = None,
    drop_probability: float | None = None,
    extra_failures: Iterable[tuple[int, int]] = (),
) -> graphs.Schedule:
    """The :class:`~planner.core.graphs.Schedule` of a scenario; ``drop_probability``
    overrides ``[comm]``'s, ``seed`` defaults to ``[dsspa].seed``, ``extra_failures`` adds
    ``(uav, round)`` kills."""
    comm = scenario.comm or CommSpec(edges=tuple(sorted(base_edges(scenario))))
    p = comm.drop_probability if drop_probability is None else float(drop_probability)
    if not 0.0 <= p < 1.0:
        raise ScenarioError("comm.drop_probability", f"must be in [0, 1), got {p}")
    outages = tuple(
        Outage(o.link[0], o.link[1], o.from_round, o.to_round, o.directed) for o in comm.outages
    )
    kills = {f.uav: f.round for f in comm.failures}
    for uav, rnd in extra_failures:
        kills[uav] = min(rnd, kills.get(uav, rnd))
    model = SeededLinkModel(
        seed=scenario.dsspa.seed if seed is None else int(seed),
        p_drop=p,
        outages=outages,
        kills=kills,
    )
    return graphs.Schedule(
        tuple(sorted(scenario.uav_ids)), base_edges(scenario), model, comm.window
    )


REFRESH = {"scan": 1e-2, "current": 1e-4}
"""How far a copy drifts before its node makes a new model (:class:`~planner.core.dsspa.
DsspaConfig`'s ``refresh``), by start: from the polished global start a copy moves little
and a new model (O(N) work) is rarely worth it; from the UAVs' formation the copies travel
far and the model must follow them."""


def make_config(
    scenario: Scenario,
    problem: Problem,
    schedule: graphs.Schedule,
    *,
    seed: int | None = None,
    max_rounds: int | None = None,
    alpha0: float | None = None,
    tolerance: float | None = None,
    patience: int | None = None,
    hold_rounds: int | None = None,
    start: str | None = None,
) -> dsspa.DsspaConfig:
    """The shared :class:`~planner.core.dsspa.DsspaConfig` of a scenario (the same on
    every node).

    The step is ``alpha0`` (``[dsspa].alpha0``, default 1) times the one the
    preconditioner chooses (:func:`planner.core.start.preconditioner`); ``start`` selects
    the common start (``scan``, the default, or ``current``).
    """
    spec = scenario.dsspa
    rounds = spec.max_rounds if max_rounds is None else max_rounds
    patience = spec.patience if patience is None else patience
    scale = spec.alpha0 if alpha0 is None else alpha0
    first = compute_start(problem, "scan" if start is None else start, scale=scale)
    span = graphs.propagation(schedule, rounds)
    return dsspa.DsspaConfig(
        alpha0=scale,
        tolerance=spec.tolerance if tolerance is None else tolerance,
        patience=patience,
        estimate_sigma_m=spec.estimate_sigma_m,
        seed=spec.seed if seed is None else int(seed),
        ack_window=spec.ack_window,
        hold_rounds=graphs.commit_hold(schedule, rounds, span)
        if hold_rounds is None
        else hold_rounds,
        min_separation_m=scenario.min_separation_m,
        precond=tuple(float(v) for v in first.precond),
        start=tuple(float(v) for v in first.x),
        fisher0=tuple(float(v) for v in first.model.fisher),
        fisher_jac=tuple(float(v) for v in first.model.fisher_jac.ravel()),
        grad0=tuple(float(v) for v in first.model.gradient),
        hessian=tuple(float(v) for v in first.model.hessian.ravel()),
        local_curvature=tuple(float(v) for v in first.model.local_curvature),
        step=tuple(float(v) for v in first.step.ravel()),
        budget_rounds=graphs.commit_budget(schedule, rounds, patience, span),
        refresh=REFRESH[first.mode],
        leader=min(schedule.nodes),
        start_evaluations=first.evaluations,
    )


def without_uavs(scenario: Scenario, lost: Iterable[int]) -> Scenario:
    """The scenario of the formation that remains when the UAVs in ``lost`` are gone.

    Each lost UAV leaves its layer (a layer left empty is dropped), the communication graph
    keeps the links among the survivors and, if that splits it, joins consecutive pieces
    by the link between their smallest ids (:func:`planner.core.graphs.reconnecting_edges`),
    so that the survivors can still agree. Deterministic: every survivor computes the same.
    """
    lost = frozenset(lost) & frozenset(scenario.uav_ids)
    if not lost:
        return scenario
    formation = build_formation(scenario)
    layers: list[LayerSpec] = []
    for spec, layer in zip(scenario.layers, formation.layers, strict=True):
        ids = tuple(i for i in layer.uav_ids if i not in lost)
        if ids:
            layers.append(LayerSpec(spec.offset_m, len(ids), ids))
    survivors = tuple(u for u in scenario.uavs if u.id not in lost)
    layer_of = {i: q for q, spec in enumerate(layers) for i in spec.uav_ids or ()}
    uavs = tuple(
        UavSpec(u.id, u.initial_enu_m, u.sigma_rad, layer_of[u.id], u.vehicle) for u in survivors
    )
    comm = scenario.comm
    if comm is not None:
        alive = sorted(u.id for u in survivors)
        edges = {e for e in comm.edges if e[0] not in lost and e[1] not in lost}
        edges |= graphs.reconnecting_edges(alive, edges)
        comm = CommSpec(
            edges=tuple(sorted(edges)),
            drop_probability=comm.drop_probability,
            outages=tuple(o for o in comm.outages if not set(o.link) & lost),
            failures=tuple(f for f in comm.failures if f.uav not in lost),
            window=comm.window,
        )
    remaining = dataclasses.replace(scenario, layers=tuple(layers), uavs=uavs, comm=comm)
    build_formation(remaining)
    return remaining


def retarget(scenario: Scenario, target_enu_m: np.ndarray) -> Scenario:
    """The scenario planned around another target position (an emitter's estimate).

    The layers stay where they are in space: each layer's offset from the target changes
    by the target's move along the layer axis, so that no UAV changes layer or altitude
    band and a re-plan only moves UAVs within their own layers.

    Raises:
        ScenarioError: the moved target leaves a layer unreachable (ring bounds).
    """
    new = np.asarray(target_enu_m, float).copy()
    shift = float((scenario.target_enu_m - new) @ scenario.basis[:, 2])
    layers = tuple(
        LayerSpec(spec.offset_m + shift, spec.count, spec.uav_ids) for spec in scenario.layers
    )
    moved = dataclasses.replace(scenario, target_enu_m=new, layers=layers)
    build_formation(moved)
    return moved


def build_epoch(
    scenario: Scenario,
    members: Iterable[int] | None = None,
    number: int = 0,
    overrides: Overrides = Overrides(),
    *,
    current_by_id: Mapping[int, np.ndarray] | None = None,
    failures: Iterable[tuple[int, int]] = (),
    check_connectivity: bool | None = None,
) -> Epoch:
    """Problem, schedule and shared configuration of ``members`` (default: every UAV).

    Args:
        scenario: the whole formation's scenario.
        members: the UAVs taking part; the others are removed (:func:`without_uavs`).
        number: the epoch's number.
        overrides: the command line's choices.
        current_by_id: the UAVs' current positions (default: the scenario's).
        failures: extra ``(uav, round)`` node kills (simulation).
        check_connectivity: check Assumption 1 over the round limit (default: in epoch 0
            only; a later epoch's graph was repaired by :func:`without_uavs`).

    Raises:
        ScenarioError: Assumption 1 cannot hold.
    """
    ids = tuple(sorted(scenario.uav_ids if members is None else members))
    remaining = without_uavs(scenario, set(scenario.uav_ids) - set(ids))
    current = None
    if current_by_id is not None:
        current = {i: current_by_id[i] for i in remaining.uav_ids}
    problem = build_problem(
        remaining,
        objective=overrides.objective,
        form=overrides.form,
        transit_weight=overrides.transit_weight,
        sigma_rad=overrides.sigma_rad,
        current_by_id=current,
    )
    rounds = remaining.dsspa.max_rounds if overrides.max_rounds is None else overrides.max_rounds
    schedule = build_schedule(
        remaining,
        seed=overrides.seed,
        drop_probability=overrides.link_loss,
        extra_failures=failures,
    )
    if number == 0 if check_connectivity is None else check_connectivity:
        graphs.check_joint_connectivity(schedule, rounds)
    config = make_config(
        remaining, problem, schedule, seed=overrides.seed, max_rounds=rounds, start=overrides.start
    )
    return Epoch(number, ids, remaining, problem, schedule, config, rounds)
