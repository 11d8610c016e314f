"""The scenario's run settings: ``[objective]`` (which cost, its form, the transit
weight), ``[dsspa]`` (step size, rounds, stopping rule, noise, seed) and ``[comm]`` (the
communication graph, link loss, outages and failures).

Validated like the rest of the scenario (:mod:`planner.config.reader`): every error
names its dotted field; unknown keys are errors. Documented in ``docs/scenarios.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.config.reader import Table, convert, type_name
from planner.core.objectives import OBJECTIVES, PAPER_FORMS
from planner.errors import ScenarioError


@dataclass(frozen=True)
class ObjectiveSpec:
    name: str = "paper"
    form: str = "exact"
    transit_weight: float = 0.0


@dataclass(frozen=True)
class DsspaSpec:
    alpha0: float = 1.0
    max_rounds: int = 2000
    tolerance: float = 1e-7
    patience: int = 10
    estimate_sigma_m: float = 0.0
    seed: int = 0
    ack_window: int = 4


@dataclass(frozen=True)
class Outage:
    link: tuple[int, int]
    from_round: int
    to_round: int
    directed: bool = False


@dataclass(frozen=True)
class Failure:
    uav: int
    round: int


@dataclass(frozen=True)
class CommSpec:
    edges: tuple[tuple[int, int], ...]
    drop_probability: float = 0.0
    outages: tuple[Outage, ...] = ()
    failures: tuple[Failure, ...] = ()
    window: int = 10


def parse_objective(t: Table | None) -> ObjectiveSpec:
    if t is None:
        return ObjectiveSpec()
    spec = ObjectiveSpec(
        name=t.get("name", "str", "paper", choices=OBJECTIVES),
        form=t.get("form", "str", "exact", choices=PAPER_FORMS),
        transit_weight=t.get("transit_weight", "float", 0.0, nonneg=True),
    )
    t.done()
    return spec


def parse_dsspa(t: Table | None) -> DsspaSpec:
    if t is None:
        return DsspaSpec()
    spec = DsspaSpec(
        alpha0=t.get("alpha0", "float", DsspaSpec.alpha0, positive=True),
        max_rounds=t.get("max_rounds", "int", DsspaSpec.max_rounds, min=1),
        tolerance=t.get("tolerance", "float", DsspaSpec.tolerance, positive=True),
        patience=t.get("patience", "int", DsspaSpec.patience, min=1),
        estimate_sigma_m=t.get("estimate_sigma_m", "float", 0.0, nonneg=True),
        seed=t.get("seed", "int", 0, min=0),
        ack_window=t.get("ack_window", "int", DsspaSpec.ack_window, min=1),
    )
    t.done()
    return spec


def parse_comm(t: Table | None, ids: set[int]) -> CommSpec | None:
    if t is None:
        return None
    raw_edges = t.data.get("edges")
    t.used.add("edges")
    if not isinstance(raw_edges, list) or not raw_edges:
        raise ScenarioError(t.sub("edges"), "must be a non-empty array of [a, b] UAV id pairs")
    edges: list[tuple[int, int]] = []
    for k, e in enumerate(raw_edges):
        pair = convert(e, "ints", f"{t.sub('edges')}[{k}]")
        if len(pair) != 2 or pair[0] == pair[1]:
            raise ScenarioError(f"{t.sub('edges')}[{k}]", "must be two different UAV ids")
        for uid in pair:
            if uid not in ids:
                raise ScenarioError(f"{t.sub('edges')}[{k}]", f"UAV {uid} is not in uavs")
        edges.append((min(pair), max(pair)))
    outages = []
    for ot in t.tables("outages", required=False):
        link = ot.get("link", "ints")
        if len(link) != 2 or link[0] not in ids or link[1] not in ids:
            raise ScenarioError(ot.sub("link"), "must be two UAV ids of the scenario")
        a = ot.get("from_round", "int", min=0)
        b = ot.get("to_round", "int", min=0)
        if b <= a:
            raise ScenarioError(ot.sub("to_round"), f"must be > from_round ({a}), got {b}")
        directed = ot.data.get("directed", False)
        ot.used.add("directed")
        if not isinstance(directed, bool):
            raise ScenarioError(ot.sub("directed"), f"must be a boolean, got {type_name(directed)}")
        ot.done()
        outages.append(Outage((link[0], link[1]), a, b, directed))
    failures = []
    for ft in t.tables("failures", required=False):
        uid = ft.get("uav", "int")
        if uid not in ids:
            raise ScenarioError(ft.sub("uav"), f"UAV {uid} is not in uavs")
        failures.append(Failure(uid, ft.get("round", "int", min=0)))
        ft.done()
    spec = CommSpec(
        edges=tuple(sorted(set(edges))),
        drop_probability=t.get("drop_probability", "float", 0.0, nonneg=True, max=0.95),
        outages=tuple(outages),
        failures=tuple(failures),
        window=t.get("window", "int", 10, min=1),
    )
    t.done()
    return spec
