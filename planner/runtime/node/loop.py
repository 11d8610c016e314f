"""The closed loop on a node, after its first plan: keep measuring, agree on the emitter,
re-plan around it when the leader says so.

Every status period the node takes one estimator step (:class:`.localiser.Localiser`)
and publishes its total and estimate in its status; it hears its neighbours' statuses
(the mesh's authenticated messages, its communication graph's neighbours) and absorbs
their totals. It reads its vehicle's position every :data:`POSITION_PERIOD_S` and
publishes it (``position_enu_m``).

The leader (the lowest member id) judges the re-plan rule (:mod:`planner.core.replan`)
every ``decide_period_s`` on its estimate. When the rule fires it announces re-plan k in
its status (``emitter.replan``: number, the estimate it plans around, the predicted gain,
the members and their positions as it knows them). Every member that sees an
announcement newer than its last plan runs :func:`planner.runtime.localise.plan_around`
from exactly those numbers — the formation's DSSPA epoch simulated in the node, the same
plan bit for bit on every node — uploads its new mission (the layered transit) and, with
``start_missions``, starts it. The plan's digest is in every status, so a node that
planned something else is seen.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Awaitable, Callable
from typing import Any

import numpy as np

from links.mesh.bus import Bus
from planner.assemble import Overrides
from planner.core.replan import (
    ReplanState,
    judge,
)
from planner.errors import PlannerError, ScenarioError
from planner.plan.document import Commit, Plan, build_plan, plan_digest
from planner.runtime.localise import plan_around
from planner.runtime.node.localiser import Localiser
from planner.runtime.node.status import NodeStatus
from planner.scenario import Scenario

log = logging.getLogger("parallax.node")

POSITION_PERIOD_S = 1.0
"""How often the node reads its vehicle's position."""
RECEIVE_SLICE_S = 0.05


def _announcement(body: Any) -> dict[str, Any] | None:
    """A leader's re-plan announcement from its status' ``emitter.replan``, or None."""
    if not isinstance(body, dict) or not isinstance(body.get("replan"), dict):
        return None
    a = body["replan"]
    try:
        number, around, members, current = (
            a["number"],
            a["around_enu_m"],
            a["members"],
            a["current"],
        )
        ok = type(number) is int and number > 0
        ok = ok and isinstance(around, list) and len(around) == 3
        ok = ok and isinstance(members, list) and all(type(m) is int for m in members)
        ok = ok and isinstance(current, dict)
        ok = ok and all(
            isinstance(v, list) and len(v) == 3 and all(type(c) in (int, float) for c in v)
            for v in current.values()
        )
        ok = ok and all(type(c) in (int, float) for c in around)
    except (KeyError, TypeError):
        return None
    return a if ok else None


class ClosedLoop:
    """The node's loop after its first commit (see the module docstring).

    Args:
        scenario, me, status, bus: the node's.
        localiser: its estimator, already fed by its sensor.
        overrides: the node's overrides (the re-plans use the same).
        clock: the formation's clock.
        position: reads the vehicle's ENU position (None: no vehicle).
        upload: uploads a plan's mission (and starts it when told to).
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
        neighbours: frozenset[int] = frozenset(),
        peer_timeout_s: float = 3.0,
    ) -> None:
        self.scenario, self.me, self.status, self.bus = scenario, me, status, bus
        self.localiser = localiser
        self.spec = localiser.spec
        self.overrides = overrides
        self.clock = clock
        self._position = position
        self._upload = upload
        self.positions: dict[int, list[float]] = {}
        self.rule = ReplanState(last_s=clock())
        self.done = 0  # the last re-plan number carried out
        self.members: tuple[int, ...] = tuple(status.members)
        self.plan_target = np.array(scenario.target_enu_m, float)
        self.slots: dict[int, np.ndarray] = {}
        self.judged: np.ndarray | None = None  # the state at the last judgement
        self.neighbours = neighbours
        self.peer_timeout_s = peer_timeout_s
        self._absent: dict[int, float] = {}
        self._force: str | None = None  # a re-plan the leader owes (a member was lost)

    def start_from(self, plan: Plan) -> None:
        """The first committed plan: where the UAVs are going."""
        self.slots = {u.id: np.array(u.enu_m) for u in plan.uavs}
        self.members = tuple(sorted(self.slots))
        self.rule = ReplanState(last_s=self.clock())  # the first plan counts

    def on_status(self, sender: int, body: dict[str, Any]) -> None:
        """A neighbour's status: its total, its position, the leader's announcement."""
        em = body.get("emitter")
        self.localiser.absorb(sender, em)
        pos = body.get("position_enu_m")
        if isinstance(pos, list) and len(pos) == 3 and all(type(v) is float for v in pos):
            self.positions[sender] = pos
        a = _announcement(em)
        if a is not None and sender == min(self.members) and a["number"] > self.done:
            self.pending = a

    pending: dict[str, Any] | None = None

    async def run(self, stop: asyncio.Event) -> None:
        """Until ``stop``: hear, judge (leader), carry out announced re-plans."""
        next_position = next_judge = self.clock()
        while not stop.is_set():
            for env in await self.bus.areceive(RECEIVE_SLICE_S):
                if env.kind == "status" and env.sender in self.members:
                    self.on_status(env.sender, env.body)
            now = self.clock()
            if now >= next_position:
                next_position = now + POSITION_PERIOD_S
                await self._refresh_position()
                self._check_members(now)
            if now >= next_judge and self.me == min(self.members):
                next_judge = now + self.spec.decide_period_s
                self._judge(now)
            if self.pending is not None:
                a, self.pending = self.pending, None
                await self._replan(a)

    async def _refresh_position(self) -> None:
        try:
            p = await self._position()
        except PlannerError as exc:
            log.warning("UAV %d: vehicle position unavailable: %s", self.me, exc)
            return
        if p is not None:
            self.status.position_enu_m = [float(v) for v in p]
            self.positions[self.me] = self.status.position_enu_m

    def _check_members(self, now: float) -> None:
        """Members whose liveliness is gone past the peer timeout are lost: a new push-sum
        generation without them (their mass is gone) and, on the leader, a re-plan."""
        alive = self.bus.alive()
        for j in self.members:
            if j == self.me or j in alive:
                self._absent.pop(j, None)
            else:
                self._absent.setdefault(j, now)
        lost = {j for j, t in self._absent.items() if now - t > self.peer_timeout_s}
        if not lost:
            return
        self.members = tuple(j for j in self.members if j not in lost)
        for j in lost:
            self._absent.pop(j, None)
        generation = len(self.scenario.uav_ids) - len(self.members)
        degree = len([j for j in self.neighbours if j in self.members])
        self.localiser.restart(self.members, degree, generation)
        self.status.members = list(self.members)
        self.judged = None
        self._force = f"lost UAV {sorted(lost)}"
        log.warning("UAV %d: lost %s; estimate generation %d", self.me, sorted(lost), generation)

    def _judge(self, now: float) -> None:
        estimator = self.localiser.estimator
        est = estimator.estimate(now + self.spec.plan_lead_s)
        if not np.all(np.isfinite(est.position_enu_m)) or not self.slots:
            return
        forced, self._force = self._force, None
        go, self.rule, gain = judge(
            self.rule,
            now,
            self.spec.replan,
            slots_enu=np.array([self.slots[i] for i in self.members]),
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
        if not go:
            return
        current = {
            str(i): self.positions.get(i, [float(v) for v in self.slots[i]]) for i in self.members
        }
        self.localiser.replan = self.pending = {
            "number": self.done + 1,
            "around_enu_m": [float(v) for v in est.position_enu_m],
            "gain": float(gain),
            "members": list(self.members),
            "current": current,
            "at_s": float(now),
            "reason": forced or "gain",
        }
        log.info(
            "UAV %d: re-plan %d around %s (%s, predicted GDOP gain %.3f)",
            self.me,
            self.done + 1,
            np.round(est.position_enu_m, 1).tolist(),
            forced or "the rule",
            gain,
        )

    async def _replan(self, a: dict[str, Any]) -> None:
        members = tuple(int(m) for m in a["members"])
        if self.me not in members:
            return
        current = {int(k): np.array(v, float) for k, v in a["current"].items()}
        around = np.array(a["around_enu_m"], float)
        try:
            epoch, res = await asyncio.to_thread(
                plan_around,
                self.scenario,
                around,
                members,
                a["number"],
                self.overrides,
                current,
            )
        except (ScenarioError, PlannerError) as exc:
            log.warning("UAV %d: re-plan %d failed: %s", self.me, a["number"], exc)
            self.done = a["number"]
            return
        assert res.x is not None and res.plan is not None
        plan = build_plan(
            epoch.problem,
            res.x,
            epoch.scenario.origin,
            epoch.scenario.layer_axis,
            converged=True,
            rounds=res.rounds,
            disagreement=res.disagreement,
            commit=Commit(epoch.members, a["number"], self.me, plan_digest(res.plan.plan)),
        )
        self.done = a["number"]
        self.plan_target = around
        self.slots = {u.id: np.array(u.enu_m) for u in plan.uavs}
        st = self.status
        st.plan_digest = plan.commit.plan_digest if plan.commit else None
        st.gdop_m = plan.gdop_m if math.isfinite(plan.gdop_m) else None
        st.replans = self.done
        log.info(
            "UAV %d: re-plan %d committed (%s, GDOP %.3f m)",
            self.me,
            self.done,
            st.plan_digest,
            plan.gdop_m,
        )
        await self._upload(plan)
