"""The closed loop on a node, after its first plan: keep measuring, agree on the emitter,
re-plan around it over the mesh when the leader says so.

Every status period the node takes one estimator step (:class:`.localiser.Localiser`)
and publishes its total and estimate in its status; it hears its neighbours' statuses
(the mesh's authenticated messages, its communication graph's neighbours) and absorbs
their totals. It reads its vehicle's position every :data:`POSITION_PERIOD_S` and
publishes it (``position_enu_m``). Members are lost by the membership rules of the
epochs (:mod:`.membership`: silent here past the peer timeout, or reported lost by a
majority): the estimate's consensus starts a new generation without them, and the
leader owes a re-plan.

The leader (the lowest member id) judges the re-plan rule (:mod:`planner.core.replan`)
every ``decide_period_s`` on its estimate. When the rule fires it announces re-plan k in
its status (:mod:`.announce`: the estimate it plans around, the members' current
positions as it knows them). Every member that hears it checks the estimate against its
own and either refuses it (``emitter.refused`` = k in its status, counted as
``replan_refused``) or starts re-plan k: the epoch of its current members around the
estimate (:func:`planner.runtime.localise.replan_epoch`), numbered members lost + k, run
by the :class:`~.epoch.EpochRunner` over the mesh like the first plan (authentication,
commit checks, loss tolerance, membership). The committed plan is stored, uploaded and,
with ``start_missions``, started.

A refusal does not split the formation: a member that hears a member refused or
abandoned the re-plan it runs (``emitter.refused`` ≥ k) abandons it and says so in its
own status, so the refusal spreads over the graph; every member keeps flying its last
plan, and the leader re-arms its rule and may announce k + 1 after the interval.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Awaitable, Callable
from typing import Any

import numpy as np

from links.mesh.bus import Bus
from planner.assemble import Epoch, Overrides
from planner.core.replan import ReplanState, judge
from planner.errors import PlannerError, ScenarioError
from planner.plan.document import Commit, Plan, build_plan, plan_digest
from planner.runtime.localise import replan_epoch
from planner.runtime.node import announce
from planner.runtime.node.announce import Announcement
from planner.runtime.node.epoch import EpochRunner, Outcome
from planner.runtime.node.localiser import Localiser
from planner.runtime.node.membership import Membership
from planner.runtime.node.status import NodeStatus
from planner.scenario import Scenario

log = logging.getLogger("parallax.node")

POSITION_PERIOD_S = 1.0
"""How often the node reads its vehicle's position (and looks for lost members)."""
RECEIVE_SLICE_S = 0.05
REFUSAL_LOG_PERIOD_S = 10.0
"""Least time between two log lines about refused announcements."""
COMMIT_FIELDS = (
    "phase",
    "epoch",
    "members",
    "committed",
    "commit_round",
    "plan_digest",
    "x",
    "gdop_m",
    "timeouts_to_commit",
    "committed_s",
)
"""What the status says of the plan flown: kept across a re-plan that does not commit."""


class ClosedLoop:
    """The node's loop after its first commit (see the module docstring).

    Args:
        scenario, me, status, bus: the node's.
        localiser: its estimator, already fed by its sensor.
        overrides: the node's overrides (the re-plans use the same).
        clock: the formation's clock.
        position: reads the vehicle's ENU position (None: no vehicle).
        upload: stores and uploads a plan's mission (and starts it when told to).
        runner, membership: the node's (the re-plans are its epochs).
        neighbours: its neighbours in the communication graph.
    """

    def __init__(
        self,
        scenario: Scenario,
        me: int,
        status: NodeStatus,
        bus: Bus,
        localiser: Localiser,
        overrides: Overrides,
        clock: Callable[[], float],
        position: Callable[[], Awaitable[np.ndarray | None]],
        upload: Callable[[Plan], Awaitable[None]],
        runner: EpochRunner,
        membership: Membership,
        neighbours: frozenset[int] = frozenset(),
    ) -> None:
        self.scenario, self.me, self.status, self.bus = scenario, me, status, bus
        self.localiser = localiser
        self.spec = localiser.spec
        self.overrides = overrides
        self.clock = clock
        self._position = position
        self._upload = upload
        self.runner, self.membership = runner, membership
        runner.abandon = lambda: self._abandon
        self.positions: dict[int, list[float]] = {}
        self.rule = ReplanState(last_s=clock())
        self.plan_target = np.array(scenario.target_enu_m, float)
        self.slots: dict[int, np.ndarray] = {}
        self.judged: np.ndarray | None = None  # the state at the last judgement
        self.neighbours = neighbours
        self.offered: Announcement | None = None  # the leader's, not yet considered
        self.running: int | None = None  # the re-plan whose epoch runs now
        self.carried_out: Announcement | None = None  # the last re-plan committed
        self._abandon: str | None = None
        self._refused_seen = 0  # the highest re-plan a member refused or abandoned
        self._force: str | None = None  # a re-plan the leader owes (a member was lost)
        self._since = runner.clock()  # the runner's clock: silence is judged on it
        self._consensus = tuple(sorted(scenario.uav_ids))  # the estimate's members
        self._refusals_logged = (-math.inf, 0)  # (when, how many refused by then)

    @property
    def members(self) -> tuple[int, ...]:
        return self.membership.members

    def start_from(self, plan: Plan) -> None:
        """The first committed plan: where the UAVs are going."""
        self.slots = {u.id: np.array(u.enu_m) for u in plan.uavs}
        self.rule = ReplanState(last_s=self.clock())  # the first plan counts
        self._since = self.runner.clock()
        self._sync_members()

    def on_status(self, sender: int, body: dict[str, Any]) -> None:
        """A neighbour's status: its total, its position, a refusal, the leader's
        announcement."""
        em = body.get("emitter")
        self.localiser.absorb(sender, em)
        pos = body.get("position_enu_m")
        if isinstance(pos, list) and len(pos) == 3 and all(type(v) is float for v in pos):
            self.positions[sender] = pos
        if sender not in self.members or not isinstance(em, dict):
            return
        refused = em.get("refused")
        if type(refused) is int and refused > self._refused_seen:
            self._refused_seen = refused
        if self.running is not None and self._refused_seen >= self.running:
            self._abandon = f"UAV {sender} refused or abandoned re-plan {self._refused_seen}"
        a = announce.parse(em)
        if a is None or sender != min(self.members) or a.number <= self.membership.replans:
            return
        if self.offered is None or a.number > self.offered.number:
            self.offered = a
            if self.running is not None and a.number > self.running:
                self._abandon = f"superseded by re-plan {a.number}"

    async def run(self, stop: asyncio.Event) -> None:
        """Until ``stop``: hear, judge (leader), carry out announced re-plans.

        Raises:
            PlannerError: a majority left this node out of the formation.
        """
        next_position = next_judge = self.clock()
        while not stop.is_set():
            for env in await self.bus.areceive(RECEIVE_SLICE_S):
                if env.kind == "status" and env.sender in self.members:
                    self.on_status(env.sender, env.body)
                elif env.kind == "state":  # a re-plan a neighbour started first
                    self.runner.hold(env)
            now = self.clock()
            if now >= next_position:
                next_position = now + POSITION_PERIOD_S
                await self._refresh_position()
                self._check_members()
            if now >= next_judge and self.me == min(self.members):
                next_judge = now + self.spec.decide_period_s
                self._judge(now)
            if self.offered is not None:
                a, self.offered = self.offered, None
                await self._consider(a)

    async def _refresh_position(self) -> None:
        try:
            p = await self._position()
        except PlannerError as exc:
            log.warning("UAV %d: vehicle position unavailable: %s", self.me, exc)
            return
        if p is not None:
            self.status.position_enu_m = [float(v) for v in p]
            self.positions[self.me] = self.status.position_enu_m

    def _check_members(self) -> None:
        """Members lost by the membership rules between epochs: the status names the new
        member list, the estimate starts a new generation, the leader owes a re-plan."""
        silent, reported = self.runner.lost_now(self.members, (), self._since)
        lost = silent | reported
        if lost:
            self.membership.lose(lost)
            how = "silent" if not reported - silent else "reported lost by a majority"
            log.warning("UAV %d: lost members %s (%s)", self.me, sorted(lost), how)
            self.status.members = list(self.members)
            self.status.epoch = self.membership.epoch_number
            self._force = f"lost UAV {sorted(lost)}"
        self._sync_members()

    def _sync_members(self) -> None:
        """A new push-sum generation when the members changed (their mass is gone)."""
        members = self.members
        if members == self._consensus:
            return
        self._consensus = members
        generation = len(self.scenario.uav_ids) - len(members)
        degree = len([j for j in self.neighbours if j in members])
        self.localiser.restart(members, degree, generation)
        self.judged = None
        log.info("UAV %d: estimate generation %d over %s", self.me, generation, list(members))

    # -- the leader ---------------------------------------------------------------------

    def _judge(self, now: float) -> None:
        estimator = self.localiser.estimator
        est = estimator.estimate(now + self.spec.plan_lead_s)
        if not np.all(np.isfinite(est.position_enu_m)) or not self.slots:
            return
        forced, self._force = self._force, None
        members = self.members
        go, self.rule, gain = judge(
            self.rule,
            now,
            self.spec.replan,
            slots_enu=np.array([self.slots[i] for i in members if i in self.slots]),
            plan_target_enu=self.plan_target,
            estimate_enu=est.position_enu_m,
            sigma_m=est.sqrt_trace_m,
            previous_enu=(
                None if self.judged is None else estimator.predict(self.judged, est.at_s)
            ),
            axis=self.scenario.basis[:, 2],
            sigma_az_rad=self.spec.sigma_az_rad,
            sigma_el_rad=self.spec.sigma_el_rad,
        )
        self.judged = est.x
        if forced is not None:
            go, gain = True, 0.0  # not the rule's: a member was lost
            self.rule = ReplanState(last_s=now, count=self.rule.count + 1, armed=False)
        if go:
            self._announce(self._announcement(est.position_enu_m, gain, now, forced))

    def _announcement(
        self, around: np.ndarray, gain: float, now: float, forced: str | None
    ) -> dict[str, Any]:
        """The status field of the next re-plan, around ``around``."""
        current = {
            str(i): self.positions.get(i, [float(v) for v in self.slots[i]])
            for i in self.members
            if i in self.positions or i in self.slots
        }
        return {
            "number": max(self.membership.replans, self._refused_seen) + 1,
            "around_enu_m": [float(v) for v in around],
            "gain": float(gain),
            "members": list(self.members),
            "current": current,
            "at_s": float(now),
            "reason": forced or "gain",
        }

    def _announce(self, field: dict[str, Any]) -> None:
        a = announce.parse({"replan": field})
        assert a is not None
        self.localiser.replan, self.offered = field, a
        log.info(
            "UAV %d: re-plan %d around %s (%s, predicted GDOP gain %.3f)",
            self.me,
            a.number,
            np.round(a.around, 1).tolist(),
            a.reason if a.reason != "gain" else "the rule",
            a.gain,
        )

    def _rearm(self) -> None:
        """The leader's re-plan did not happen: try again after the interval."""
        if self.me == min(self.members):
            self.rule = ReplanState(last_s=self.clock(), count=self.rule.count, armed=True)

    # -- every member -------------------------------------------------------------------

    async def _consider(self, a: Announcement) -> None:
        """Check the leader's announcement; refuse it or carry it out over the mesh."""
        if a.number <= self.membership.replans:
            return
        self.membership.start_replan(a.number)  # counted, whether carried out or not
        if self.me not in a.members:
            return  # the leader counts this node lost: the membership rules settle it
        if self._refused_seen >= a.number:
            log.warning("UAV %d: re-plan %d: refused by a member already", self.me, a.number)
            self._rearm()
            return
        own = self.localiser.estimator.estimate(a.at_s + self.spec.plan_lead_s)
        why = None if self.me == min(self.members) else announce.refusal(a, own)
        if why is not None:
            self._refuse(a, why)
            return
        await self._carry_out(a)

    def _refuse(self, a: Announcement, why: str) -> None:
        self.runner.replan_refused += 1
        self.localiser.refused = max(self.localiser.refused or 0, a.number)
        self._refused_seen = max(self._refused_seen, a.number)
        self._rearm()
        at, before = self._refusals_logged
        now = self.clock()
        if now - at >= REFUSAL_LOG_PERIOD_S:
            n = self.runner.replan_refused - before
            log.warning("UAV %d: refused %s (%d refused since the last line)", self.me, why, n)
            self._refusals_logged = (now, self.runner.replan_refused)

    async def _carry_out(self, a: Announcement) -> None:
        """Re-plan ``a``'s epochs over the mesh until one commits, is abandoned, or the
        node stops; the status keeps the plan flown unless a new one commits."""
        saved = {f: getattr(self.status, f) for f in COMMIT_FIELDS}
        self.running, self._abandon = a.number, None
        try:
            while True:
                try:
                    epoch = await asyncio.to_thread(self._epoch_for, a)
                    outcome = await self.runner.run(epoch)
                except (ScenarioError, PlannerError) as exc:
                    log.warning("UAV %d: re-plan %d failed: %s", self.me, a.number, exc)
                    outcome = Outcome.ABANDONED
                self._sync_members()
                if outcome is Outcome.COMMITTED:
                    await self._adopt(epoch, a)
                    return
                if outcome is Outcome.EXCLUDED:
                    raise PlannerError(f"UAV {self.me} was left out of the formation by its peers")
                if outcome is not Outcome.REPLAN:  # abandoned or stopped: the old plan
                    self._restore(saved)
                    if outcome is Outcome.ABANDONED:
                        self.localiser.refused = max(self.localiser.refused or 0, a.number)
                        self._rearm()
                    return
        finally:
            self.running, self._abandon = None, None

    def _epoch_for(self, a: Announcement) -> Epoch:
        """Re-plan ``a``'s epoch of this node's current members; positions the leader did
        not announce are the plan's slots (the same on every member)."""
        members = self.members
        initial = self.scenario.initial_positions()
        current = {
            i: a.current[i] if i in a.current else self.slots.get(i, initial[i]) for i in members
        }
        return replan_epoch(
            self.scenario, a.around, members, self.membership.epoch_number, self.overrides, current
        )

    def _restore(self, saved: dict[str, Any]) -> None:
        st = self.status
        for f, v in saved.items():
            setattr(st, f, v)
        if tuple(st.members) != self.members:  # members lost meanwhile
            st.members, st.epoch = list(self.members), self.membership.epoch_number

    async def _adopt(self, epoch: Epoch, a: Announcement) -> None:
        state = self.runner.commit_state
        committed = None if state is None else state.agreement.committed
        assert committed is not None
        plan = build_plan(
            epoch.problem,
            committed.x(),
            epoch.scenario.origin,
            epoch.scenario.layer_axis,
            converged=True,
            rounds=self.status.commit_round + 1,
            disagreement=0.0,
            commit=Commit(epoch.members, epoch.number, self.me, plan_digest(committed.plan)),
        )
        self.carried_out = a
        self.plan_target = a.around
        self.slots = {u.id: np.array(u.enu_m) for u in plan.uavs}
        st = self.status
        st.replans = a.number
        log.info(
            "UAV %d: re-plan %d committed over the mesh (epoch %d, %s, GDOP %.3f m)",
            self.me,
            a.number,
            epoch.number,
            st.plan_digest,
            plan.gdop_m,
        )
        await self._upload(plan)
