"""In-process simulation: N node states through :func:`planner.core.dsspa.step` over a schedule.

Round t: every node alive at t absorbs the round t − 1 messages that the schedule
delivers to it (decided by the message's round), steps, and broadcasts. Which messages
those are is :class:`planner.runtime.rounds.RoundBook`'s rule, the one the onboard node
follows too. The run stops when every surviving node has committed, or at
``max_rounds``. Nothing here reads clocks or writes anything; progress goes to an
optional callback.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.assemble import Overrides, build_epoch
from planner.core import agreement as ag
from planner.core import dsspa, graphs
from planner.core.objectives import Problem
from planner.core.pushsum import distance as pushsum_distance
from planner.core.status import Status
from planner.runtime.networks import NodeByNode, Vectorised
from planner.scenario import Scenario


class SimulationStatus(Status):
    """Status codes of :class:`SimulationResult`."""

    SUCCESS = 0, "every surviving node committed the same plan", True
    NOT_COMMITTED = 1, "round limit reached before every surviving node committed", False
    """``max_rounds`` was reached before every surviving node committed."""
    CONFLICT = 2, "nodes committed different plans", False
    """Two nodes committed different plans (never expected; reported, not hidden)."""


SUCCESS = SimulationStatus.SUCCESS
NOT_COMMITTED = SimulationStatus.NOT_COMMITTED
CONFLICT = SimulationStatus.CONFLICT


@dataclass(frozen=True)
class Traces:
    """Per-round records (row t = after round t). Node columns follow ``ids``.

    Attributes:
        ids: node ids (columns).
        local_cost: f_i at node i's fused copy v_i with its own target estimate ``(R, N)``.
        global_estimate: node i's estimate of the global cost: Σ_j f_j at its copy x_i with
            its own target estimate ``(R, N)`` (NaN where not recorded / dead).
        global_cost: the true global cost at node i's copy ``(R, N)``.
        disagreement: max over nodes of :func:`planner.core.dsspa.distance` to the lowest alive
            id's copy ``(R,)``.
        converged: number of converged nodes ``(R,)``.
        committed: number of committed nodes ``(R,)``.
    """

    ids: tuple[int, ...]
    local_cost: np.ndarray
    global_estimate: np.ndarray
    global_cost: np.ndarray
    disagreement: np.ndarray
    converged: np.ndarray
    committed: np.ndarray


@dataclass(frozen=True)
class SimulationResult:
    """Outcome of :func:`simulate`.

    Attributes:
        status: :data:`SUCCESS`, :data:`NOT_COMMITTED` or :data:`CONFLICT`.
        message: status in words.
        rounds: rounds run.
        x: the committed plan (dequantised) or ``None``.
        plan: the committed quantised proposal or ``None``.
        first_converged: first round at which some node converged (−1: none).
        all_converged: first round at which every surviving node had converged (−1).
        commit_round: round at which the last surviving node committed (−1).
        alive: ids alive at the end.
        states: final state of every node (dead ones frozen at their last round).
        disagreement: max relative distance of a surviving node's estimate to ``x``
            (to the lowest id's estimate if nothing was committed).
        messages: messages delivered.
        message_bytes: bytes of the ``state`` bodies delivered
            (:class:`~planner.core.message.StateMessage`, as a node sends them), only
            counted when ``count_bytes``.
        traces: per-round records, or ``None`` when ``record`` is off.
        cut: when nothing was committed, the survivors the last window's links did not
            join to the smallest survivor (empty otherwise: then the round limit was the
            reason).
    """

    status: int
    message: str
    rounds: int
    x: np.ndarray | None
    plan: ag.Proposal | None
    first_converged: int
    all_converged: int
    commit_round: int
    alive: tuple[int, ...]
    states: dict[int, dsspa.NodeState]
    disagreement: float
    messages: int
    message_bytes: int
    traces: Traces | None = field(default=None, repr=False)
    cut: tuple[int, ...] = ()

    @property
    def converged(self) -> bool:
        return SimulationStatus(self.status).success


Progress = Callable[[int, int, int, float], None]
"""progress(round, converged nodes, committed nodes, disagreement)."""


def simulate(
    problem: Problem,
    schedule: graphs.Schedule,
    config: dsspa.DsspaConfig,
    /,
    *,
    max_rounds: int,
    record: bool = True,
    progress: Progress | None = None,
    progress_every: int = 50,
    x0_by_id: dict[int, np.ndarray] | None = None,
    count_bytes: bool = False,
    batch: bool | None = None,
) -> SimulationResult:
    """Run every node's DSSPA step over the schedule until all survivors commit.

    Args:
        problem: the planning problem.
        schedule: the time-varying communication graph.
        config: shared DSSPA parameters.
        max_rounds: round limit.
        record: keep per-round :class:`Traces` (costs an extra global-cost evaluation per
            node and round).
        progress: callback, every ``progress_every`` rounds and at the end.
        x0_by_id: initial copy of each node (default: the config's start for all).
        count_bytes: measure the JSON size of delivered messages.
        batch: step all nodes as arrays (:class:`planner.runtime.fleet.Fleet`) instead of
            calling :func:`~planner.core.dsspa.step` per node (what the onboard node runs).
            Same mathematics, rounding may differ in the last bits; default: on from 64
            nodes.
    """
    if batch is None:
        batch = len(schedule.nodes) >= 64
    ids = schedule.nodes
    net: NodeByNode | Vectorised = (Vectorised if batch else NodeByNode)(
        problem, schedule, config, x0_by_id, count_bytes=count_bytes
    )
    rec = _Recorder(problem, config, ids) if record else None
    first_conv = all_conv = -1
    rounds = 0
    for t in range(max_rounds):
        rounds = t + 1
        alive = [i for i in ids if schedule.alive(i, t)]
        loc = net.step(t, alive)
        xs, conv, comm, targets = net.view(alive)
        n_conv, n_comm = int(conv.sum()), int(comm.sum())
        dis = float(pushsum_distance(xs, xs[0])) if len(xs) > 1 else 0.0
        if n_conv and first_conv < 0:
            first_conv = t
        if alive and n_conv == len(alive) and all_conv < 0:
            all_conv = t
        if rec is not None:
            rec.add(alive, xs, targets, loc, dis, n_conv, n_comm)
        if progress is not None and (t % progress_every == 0):
            progress(t, n_conv, n_comm, dis)
        if alive and n_comm == len(alive):
            break
    return _result(net, rounds, first_conv, all_conv, rec, progress)


class _Recorder:
    """The per-round records of :class:`Traces`."""

    def __init__(self, problem: Problem, config: dsspa.DsspaConfig, ids: tuple[int, ...]):
        self.problem, self.config, self.ids = problem, config, ids
        self.col = {i: k for k, i in enumerate(ids)}
        self.rows: tuple[list[Any], ...] = ([], [], [], [], [], [])

    def add(
        self,
        alive: list[int],
        xs: np.ndarray,
        targets: np.ndarray,
        loc: np.ndarray,
        dis: float,
        n_conv: int,
        n_comm: int,
    ) -> None:
        gest = np.full(len(self.ids), math.nan)
        gtrue = np.full(len(self.ids), math.nan)
        for k, i in enumerate(alive):
            gest[self.col[i]] = self.problem.global_cost(xs[k], targets[k])
            gtrue[self.col[i]] = self.problem.global_cost(xs[k])
        for row, value in zip(self.rows, (loc, gest, gtrue, dis, n_conv, n_comm), strict=True):
            row.append(value)

    def traces(self) -> Traces:
        n = len(self.ids)
        local, gest, gtrue, dis, conv, comm = self.rows
        return Traces(
            ids=self.ids,
            local_cost=np.array(local).reshape(-1, n),
            global_estimate=np.array(gest).reshape(-1, n),
            global_cost=np.array(gtrue).reshape(-1, n),
            disagreement=np.array(dis),
            converged=np.array(conv, dtype=int),
            committed=np.array(comm, dtype=int),
        )


def _result(
    net: NodeByNode | Vectorised,
    rounds: int,
    first_conv: int,
    all_conv: int,
    rec: _Recorder | None,
    progress: Progress | None,
) -> SimulationResult:
    states = net.final_states()
    alive_end = tuple(i for i in net.ids if net.schedule.alive(i, rounds - 1))
    commits = {i: states[i].agreement.committed for i in alive_end}
    plans = {c for c in commits.values() if c is not None}
    conflict = any(states[i].agreement.conflict for i in alive_end) or len(plans) > 1
    if conflict:
        status = CONFLICT
    elif alive_end and all(c is not None for c in commits.values()):
        status = SUCCESS
    else:
        status = NOT_COMMITTED
    plan = next(iter(plans)) if len(plans) == 1 else None
    x = None if plan is None else plan.x()
    ref = x if x is not None else (states[alive_end[0]].x if alive_end else None)
    disagreement = (
        max(dsspa.distance(states[i].x, ref) for i in alive_end) if ref is not None else math.nan
    )
    commit_round = (
        max(states[i].agreement.commit_round for i in alive_end) if status == SUCCESS else -1
    )
    if progress is not None:
        progress(rounds - 1, sum(states[i].converged for i in alive_end), len(plans), disagreement)
    cut = graphs.cut_nodes(net.schedule, rounds - 1) if status != SUCCESS else ()
    message = status.message
    if cut:
        message += (
            f"; the graph is cut: UAVs {list(cut)} had no two-way link to UAV "
            f"{min(alive_end)} in the last {net.schedule.window} rounds"
        )
    return SimulationResult(
        status=status,
        message=message,
        rounds=rounds,
        x=x,
        plan=plan,
        first_converged=first_conv,
        all_converged=all_conv,
        commit_round=commit_round,
        alive=alive_end,
        states=states,
        disagreement=disagreement,
        messages=net.delivered,
        message_bytes=net.nbytes,
        traces=None if rec is None else rec.traces(),
        cut=cut,
    )


# --- from a scenario -------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """Everything :func:`run_scenario` built and got."""

    problem: Problem
    schedule: graphs.Schedule
    config: dsspa.DsspaConfig
    result: SimulationResult
    max_rounds: int


def run_scenario(
    scenario: Scenario,
    *,
    objective: str | None = None,
    form: str | None = None,
    link_loss: float | None = None,
    seed: int | None = None,
    sigma_rad: float | None = None,
    transit_weight: float | None = None,
    max_rounds: int | None = None,
    failures: Iterable[tuple[int, int]] = (),
    record: bool = True,
    check_connectivity: bool = True,
    progress: Progress | None = None,
    count_bytes: bool = False,
    start: str | None = None,
) -> Run:
    """Build problem, schedule and config from a scenario and simulate it.

    ``link_loss`` overrides ``[comm].drop_probability``; ``seed`` overrides ``[dsspa].seed``
    (links and target-estimate noise); ``failures`` adds ``(uav, round)`` node kills;
    ``start`` is ``scan`` (the global start, default) or ``current`` (the UAVs' formation).
    Raises :class:`~planner.errors.ScenarioError` if Assumption 1 cannot hold.
    """
    epoch = build_epoch(
        scenario,
        overrides=Overrides(
            objective=objective,
            form=form,
            sigma_rad=sigma_rad,
            transit_weight=transit_weight,
            link_loss=link_loss,
            seed=seed,
            max_rounds=max_rounds,
            start=start,
        ),
        failures=failures,
        check_connectivity=check_connectivity,
    )
    result = simulate(
        epoch.problem,
        epoch.schedule,
        epoch.config,
        max_rounds=epoch.max_rounds,
        record=record,
        progress=progress,
        count_bytes=count_bytes,
    )
    return Run(epoch.problem, epoch.schedule, epoch.config, result, epoch.max_rounds)
