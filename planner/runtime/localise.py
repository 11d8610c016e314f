"""The closed loop in one process: measure bearings, agree on the emitter, re-plan.

The same pieces as the nodes use — :class:`planner.core.estimator.NodeEstimator` per UAV,
push-sum totals delivered by the scenario's seeded link model, the re-plan rule of
:mod:`planner.core.replan`, DSSPA epochs built by :func:`planner.assemble.build_epoch`
around the estimate (:func:`planner.assemble.retarget`) — on simulated time, with
vehicles that fly to their slots at the simulator's speeds
(:func:`links.mavlink.mock.flight.step_towards`, the mock vehicle's own kinematics) and
a hidden emitter whose noisy bearings each UAV takes from where it actually is.

One tick is the consensus round period. Every tick: vehicles move; every 1/rate s each
UAV takes a bearing; each node relinearises, splits and broadcasts its total, hears its
neighbours' (those the link model delivers), fuses. Every ``decide_period_s`` the
leader (lowest live id) judges the predicted gain of a plan around its estimate; a
re-plan is one DSSPA epoch of the live members. A killed UAV falls silent; after
``loss_timeout_s`` the others start a new push-sum generation without it and re-plan.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from links.mavlink.mock.flight import step_towards
from planner.assemble import Epoch, Overrides, build_epoch, build_schedule, retarget
from planner.core import localisation as loc
from planner.core.emitter import TrueEmitter, noisy_bearings
from planner.core.estimator import NodeEstimator
from planner.core.replan import (
    ReplanState,
    judge,
)
from planner.errors import PlannerError, ScenarioError
from planner.runtime.simulate import SimulationResult, simulate
from planner.scenario import Scenario


@dataclass(frozen=True)
class LoopOptions:
    """How one in-process run goes.

    Attributes:
        duration_s: simulated time.
        seed: seed of the bearing noise (and of the link drops, offset).
        link_loss: drop probability per link, direction and round (None: the scenario's).
        kill: ``(uav, time_s)``: that UAV stops at that time.
        replan: close the loop (False: fly the first plan and only measure).
        emitter: the hidden emitter (None: ``[localisation.simulator]``'s).
        loss_timeout_s: silence after which the others drop a killed UAV.
        keep_traces: record the leader's estimate every decision period.
    """

    duration_s: float = 400.0
    seed: int = 0
    link_loss: float | None = None
    kill: tuple[int, float] | None = None
    replan: bool = True
    emitter: TrueEmitter | None = None
    loss_timeout_s: float = 3.0
    keep_traces: bool = True


@dataclass(frozen=True)
class Replan:
    """One re-plan: when, why (the predicted gain), around what, by whom."""

    t_s: float
    number: int
    predicted_gain: float
    reason: str
    around_enu_m: tuple[float, float, float]
    members: tuple[int, ...]
    gdop_before_m: float
    gdop_after_m: float


@dataclass
class LoopResult:
    """What a run shows (errors in metres, about the true emitter)."""

    truth: TrueEmitter
    times_s: list[float] = field(default_factory=list)
    error_m: list[float] = field(default_factory=list)
    sqrt_trace_m: list[float] = field(default_factory=list)
    spread_m: list[float] = field(default_factory=list)
    crlb_m: list[float] = field(default_factory=list)
    replans: list[Replan] = field(default_factory=list)
    final_error_m: float = float("nan")
    final_sqrt_trace_m: float = float("nan")
    crlb_sqrt_trace_m: float = float("nan")
    final_spread_m: float = float("nan")
    bearings: int = 0
    alive: tuple[int, ...] = ()
    final_estimates: dict[int, np.ndarray] = field(default_factory=dict)


def replan_epoch(
    scenario: Scenario,
    around: np.ndarray,
    members: tuple[int, ...],
    number: int,
    overrides: Overrides,
    current: dict[int, np.ndarray],
) -> Epoch:
    """The DSSPA epoch of a re-plan: ``members`` planned around ``around`` (the layers kept
    in space, :func:`planner.assemble.retarget`) from the UAVs' ``current`` positions.
    What every node of a re-plan builds and runs over the mesh, and what
    :func:`plan_around` simulates.

    Raises:
        ScenarioError: the layers cannot be planned around ``around``.
    """
    moved = retarget(scenario, around)
    return build_epoch(
        moved, members, number, overrides, current_by_id=current, check_connectivity=False
    )


def plan_around(
    scenario: Scenario,
    around: np.ndarray,
    members: tuple[int, ...],
    number: int,
    overrides: Overrides,
    current: dict[int, np.ndarray],
) -> tuple[Epoch, SimulationResult]:
    """One DSSPA epoch of ``members`` (:func:`replan_epoch`; every node of them simulated,
    the scenario's seeded link model) planned around ``around`` from the UAVs' ``current``
    positions.

    Deterministic: the same arguments give the same plan bit for bit; the nodes run the
    same epoch over the mesh, and with every message delivered as the link model says
    they commit this plan.

    Raises:
        ScenarioError: the layers cannot be planned around ``around``.
        PlannerError: the epoch did not commit.
    """
    epoch = replan_epoch(scenario, around, members, number, overrides, current)
    res = simulate(
        epoch.problem, epoch.schedule, epoch.config, max_rounds=epoch.max_rounds, record=False
    )
    if res.x is None or res.plan is None:
        raise PlannerError(f"re-plan {number}: no committed plan ({res.message})")
    return epoch, res


class _Loop:
    def __init__(self, scenario: Scenario, options: LoopOptions) -> None:
        spec = scenario.localisation
        if spec is None:
            raise ScenarioError("localisation", "the scenario has no [localisation] section")
        sim = spec.simulator
        truth = options.emitter or (sim.emitter if sim is not None else None)
        if truth is None:
            raise ScenarioError("localisation.simulator", "is required to simulate the loop")
        self.scenario, self.spec, self.opt, self.truth = scenario, spec, options, truth
        self.speed = (sim.speed_h_mps, sim.speed_v_mps) if sim else (12.0, 3.0)
        self.rng = np.random.default_rng([options.seed, 13])
        self.schedule = build_schedule(
            scenario, seed=options.seed + 1000, drop_probability=options.link_loss
        )
        self.ids = tuple(sorted(scenario.uav_ids))
        self.alive = set(self.ids)
        self.members = self.ids
        self.pos = {i: np.array(p, float) for i, p in scenario.initial_positions().items()}
        self.goal = dict(self.pos)
        est_cfg = spec.estimator(scenario.target_enu_m)
        self.nodes = {
            i: NodeEstimator(est_cfg, self.ids, self._degree(i, self.ids), 0.0) for i in self.ids
        }
        self.taken: dict[int, list[loc.Bearings]] = {i: [] for i in self.ids}
        self.rule_state = ReplanState()
        self.judged: np.ndarray | None = None  # the state at the last judgement
        self.epoch = 0
        self.plan_target = np.array(scenario.target_enu_m, float)
        self.result = LoopResult(truth=truth)
        self.round = 0

    def _degree(self, me: int, members: tuple[int, ...]) -> int:
        return sum(1 for j in self.schedule.neighbours(me) if j in members)

    # -- planning --------------------------------------------------------------------

    def plan(self, around: np.ndarray, now: float, gain: float, reason: str) -> None:
        """One DSSPA epoch of the members around ``around``; the UAVs fly to its slots."""
        current = {i: self.pos[i] for i in self.members}
        try:
            epoch, res = plan_around(
                self.scenario, around, self.members, self.epoch, Overrides(), current
            )
        except ScenarioError:
            return  # the estimate is where the layers cannot be planned: keep flying
        before = self._gdop(list(self.goal[i] for i in self.members), around)
        slots = epoch.problem.positions(res.x)
        self.goal.update({i: np.asarray(slots[i], float) for i in self.members})
        after = self._gdop([self.goal[i] for i in self.members], around)
        self.plan_target = np.asarray(around, float)
        self.result.replans.append(
            Replan(
                now,
                self.epoch,
                gain,
                reason,
                tuple(float(v) for v in around),
                self.members,
                before,
                after,
            )
        )
        self.epoch += 1

    def _gdop(self, sensors: list[np.ndarray], around: np.ndarray) -> float:
        return loc.crlb_sqrt_trace(
            loc.snapshot_fisher(
                np.array(sensors), around, self.spec.sigma_az_rad, self.spec.sigma_el_rad
            )
        )

    def judge(self, now: float) -> None:
        node = self.nodes[min(self.members)]
        est = node.estimate(now + self.spec.plan_lead_s)
        around = est.position_enu_m
        go, self.rule_state, gain = judge(
            self.rule_state,
            now,
            self.spec.replan,
            slots_enu=np.array([self.goal[i] for i in self.members]),
            plan_target_enu=self.plan_target,
            estimate_enu=around,
            sigma_m=est.sqrt_trace_m,
            previous_enu=None if self.judged is None else node.predict(self.judged, est.at_s),
            axis=self.scenario.basis[:, 2],
            sigma_az_rad=self.spec.sigma_az_rad,
            sigma_el_rad=self.spec.sigma_el_rad,
        )
        self.judged = est.x  # a moving emitter's state is judged where it says it is now
        if go:
            self.plan(around, now, gain, "gain")

    # -- one tick ------------------------------------------------------------------------

    def tick(self, now: float, dt: float, measure: bool) -> None:
        h, v = self.speed
        for i in self.alive:
            moved, _ = step_towards(
                tuple(self.pos[i]), tuple(self.goal[i]), speed_h_mps=h, speed_v_mps=v, dt_s=dt
            )
            self.pos[i] = np.array(moved)
        if measure:
            for i in sorted(self.alive):
                b = noisy_bearings(
                    self.truth,
                    np.array([now]),
                    self.pos[i][None, :],
                    self.spec.sigma_az_rad,
                    self.spec.sigma_el_rad,
                    self.rng,
                )
                self.nodes[i].add(b, now)
                self.taken[i].append(b)
                self.result.bearings += 1
        totals = {i: self.nodes[i].round(now) for i in sorted(self.alive)}
        for s, total in totals.items():
            for r in self.schedule.neighbours(s):
                if r in self.alive and self.schedule.model.accepts(s, r, self.round):
                    self.nodes[r].absorb(s, total)
        for i in self.alive:
            self.nodes[i].update(now)
        self.round += 1

    def lose(self, uav: int, now: float) -> None:
        """The others drop ``uav``: a new generation and a re-plan without it."""
        self.members = tuple(i for i in self.members if i != uav)
        self.judged = None  # the new generation has its own reference time
        for i in self.members:
            self.nodes[i].restart(self.members, self._degree(i, self.members), self.epoch, now)
        leader = min(self.members)
        around = self.nodes[leader].estimate(now + self.spec.plan_lead_s).position_enu_m
        self.plan(around, now, float("nan"), f"lost UAV {uav}")

    # -- what the run shows ---------------------------------------------------------------

    def record(self, now: float) -> None:
        leader = min(self.members)
        est = self.nodes[leader].estimate(now)
        truth = self.truth.at(now)
        res = self.result
        res.times_s.append(now)
        res.error_m.append(float(np.linalg.norm(est.position_enu_m - truth)))
        res.sqrt_trace_m.append(est.sqrt_trace_m)
        res.spread_m.append(self.spread(now))
        res.crlb_m.append(self.crlb(now))

    def spread(self, now: float) -> float:
        """Largest distance between two live nodes' position estimates."""
        pts = np.array([self.nodes[i].estimate(now).position_enu_m for i in self.members])
        return float(np.max(np.linalg.norm(pts - pts[0], axis=1))) if len(pts) else 0.0

    def crlb(self, now: float) -> float:
        """√trace of the position CRLB at ``now`` of the bearings the members hold (the
        geometry actually flown), prior included, about the true emitter."""
        leader = self.nodes[min(self.members)]
        cfg, t_ref = leader.config, leader.t_ref_s
        info = leader.prior[0].copy()
        for i in self.members:
            b = loc.Bearings.concat(self.taken[i])
            if cfg.window_s is not None:
                b = b.take(b.t_s >= now - cfg.window_s)
            if leader.t_ref_s > 0.0:
                b = b.take(b.t_s >= self.restart_s)
            info += loc.fisher(b, self.truth.state(t_ref, cfg.motion), cfg.motion, t_ref)
        x = self.truth.state(t_ref, cfg.motion)
        _, cov = loc.fuse(info, info @ x)
        _, pcov = loc.position_now(x, cov, now, cfg.motion, t_ref)
        return float(np.sqrt(np.trace(pcov)))

    restart_s = 0.0


def run_loop(scenario: Scenario, options: LoopOptions = LoopOptions()) -> LoopResult:
    """One in-process run of the closed loop (see the module docstring)."""
    loop = _Loop(scenario, options)
    spec = loop.spec
    dt = spec.round_period_s
    n_ticks = round(options.duration_s / dt)
    sense_every = max(1, round(1.0 / (spec.sensor_rate_hz * dt)))
    decide_every = max(1, round(spec.decide_period_s / dt))
    loop.plan(np.array(scenario.target_enu_m, float), 0.0, float("nan"), "start")
    loop.rule_state = ReplanState(last_s=0.0)  # the first plan counts for the interval
    lost_at: tuple[int, float] | None = None
    for k in range(1, n_ticks + 1):
        now = k * dt
        if options.kill is not None and lost_at is None and now >= options.kill[1]:
            loop.alive.discard(options.kill[0])
            lost_at = (options.kill[0], now)
        loop.tick(now, dt, measure=k % sense_every == 0)
        lost = lost_at is not None and lost_at[0] in loop.members
        if lost and now >= lost_at[1] + options.loss_timeout_s:
            loop.restart_s = now
            loop.lose(lost_at[0], now)
        if k % decide_every == 0:
            if options.replan:
                loop.judge(now)
            if options.keep_traces:
                loop.record(now)
    end = n_ticks * dt
    res = loop.result
    leader = loop.nodes[min(loop.members)].estimate(end)
    res.final_error_m = float(np.linalg.norm(leader.position_enu_m - loop.truth.at(end)))
    res.final_sqrt_trace_m = leader.sqrt_trace_m
    res.crlb_sqrt_trace_m = loop.crlb(end)
    res.final_spread_m = loop.spread(end)
    res.alive = tuple(sorted(loop.members))
    res.final_estimates = {i: loop.nodes[i].estimate(end).position_enu_m for i in loop.members}
    return res
