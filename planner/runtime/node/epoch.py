"""One epoch of a node's DSSPA rounds over the mesh.

The round rules are :class:`planner.runtime.rounds.RoundBook`'s, the simulation's own;
this module adds only what a real node needs around them: publishing, receiving with a
round timeout, telling members lost and epochs changed, pacing, and reporting.

Round t ≥ 1: publish the round t − 1 message, wait (up to the round timeout) until the
book has every expected round t − 1 message, re-plan if a member is lost, pace, step on
the book's inbox. Once committed and every neighbour has committed, send a last message
marked final and leave.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Iterable
from enum import Enum
from typing import Any

import numpy as np

from links.mesh.bus import Bus
from links.mesh.wire import Envelope
from planner.assemble import Epoch
from planner.core import dsspa
from planner.core.message import StateMessage
from planner.errors import PlannerError
from planner.plan.document import plan_digest
from planner.runtime.node.membership import Membership, Verdict
from planner.runtime.node.mesh import LISTENED_KINDS, ScheduleLinks, publish_state
from planner.runtime.node.options import NodeOptions
from planner.runtime.node.status import FINISHED_PHASES, NodeStatus
from planner.runtime.node.timing import pause
from planner.runtime.rounds import RoundBook

log = logging.getLogger("parallax.node")

RECEIVE_SLICE_S = 0.05
"""Longest single wait for messages (the stop event is looked at in between)."""


class Outcome(Enum):
    """How an epoch ended."""

    COMMITTED = "committed"
    REPLAN = "replan"
    EXCLUDED = "excluded"
    STOPPED = "stopped"


class EpochRunner:
    """Runs a node's epochs, one at a time, and keeps what outlives them.

    Attributes:
        commit_state: the DSSPA state at this node's commit (of the last epoch).
        epoch: the epoch being run (or last run).
        last_x: this node's copy and target estimate after its last step.
        malformed, stale_epoch: state messages refused by the node (counted in status).
    """

    def __init__(
        self,
        bus: Bus,
        options: NodeOptions,
        status: NodeStatus,
        membership: Membership,
        links: ScheduleLinks,
        *,
        clock: Callable[[], float],
        stop: asyncio.Event,
    ) -> None:
        self.me = options.node_id
        self.bus = bus
        self.options = options
        self.status = status
        self.membership = membership
        self.links = links
        self.clock = clock
        self.stop = stop
        self.commit_state: dsspa.NodeState | None = None
        self.epoch: Epoch | None = None
        self.last_x: tuple[np.ndarray, np.ndarray] | None = None
        self.malformed = 0
        self.stale_epoch = 0
        self._carry: list[Envelope] = []
        self._last_heard: dict[int, float] = {}
        self.on_status: Callable[[int, dict[str, Any]], None] | None = None
        """Also told every status heard (the closed loop's estimate consensus)."""

    def rejections(self) -> dict[str, int]:
        """The mesh's rejections and the node's own."""
        out = dict(self.bus.rejections())
        out["malformed_body"] = self.malformed
        out["stale_epoch"] = self.stale_epoch
        return out

    def global_cost(self) -> float | None:
        """This node's estimate of the global objective at its copy."""
        if self.epoch is None or self.last_x is None:
            return None
        x, target = self.last_x
        return self.epoch.problem.global_cost(x, target)

    async def run(self, epoch: Epoch) -> Outcome:
        """Run one epoch until it commits, changes, or the node is stopped."""
        book = self._begin(epoch)
        problem, config = epoch.problem, epoch.config
        state = dsspa.init_state(problem, self.me, config=config)
        state, msg = dsspa.step(state, [], 0, problem=problem, config=config)
        carried, self._carry = self._carry, []
        if carried:  # messages of this epoch that arrived while the last one ended
            self._absorb(carried, epoch, book)
        committed = False
        heard_at: dict[int, int] = {}  # neighbour -> last round one of its messages was used
        for t in range(1, epoch.max_rounds):
            if self.stop.is_set():
                return Outcome.STOPPED
            publish_state(self.bus, self.status, epoch, msg)
            started = self.clock()
            outcome = await self._gather(epoch, book, t)
            if outcome is not None:
                return outcome
            if self._lose_silent(epoch, book):
                return Outcome.REPLAN
            left = self.options.round_period_s - (self.clock() - started)
            if left > 0:
                await pause(self.stop, left)
            inbox = book.inbox(t)
            heard_at.update((m.sender, t) for m in inbox)
            state, msg = dsspa.step(state, inbox, t, problem=problem, config=config)
            self._report(epoch, state, t)
            if state.agreement.committed is not None and not committed:
                committed = True
                self.commit_state = state
                self.status.committed_s = self.clock()
            if committed and book.done():
                # a last message, marked final, so that no neighbour waits for us again
                publish_state(self.bus, self.status, epoch, msg, final=True)
                return Outcome.COMMITTED
        raise PlannerError(no_commit_message(book.neighbours, heard_at, epoch))

    def _begin(self, epoch: Epoch) -> RoundBook:
        me, st = self.me, self.status
        st.phase = "planning"
        st.epoch = epoch.number
        st.members = list(epoch.members)
        if st.committed:  # a member was lost after this node had committed
            st.forget_commit()
        log.info("UAV %d: epoch %d with members %s", me, epoch.number, list(epoch.members))
        self.epoch = epoch
        self.commit_state = None
        self.last_x = None  # of another problem
        self.links.follow(epoch.schedule)
        neighbours = [j for j in epoch.schedule.neighbours(me) if j in epoch.members]
        self.bus.listen_to(neighbours, LISTENED_KINDS)  # new neighbours after a re-plan
        now = self.clock()
        self._last_heard = {j: now for j in epoch.members}
        return RoundBook(me, neighbours, epoch.schedule)

    async def _gather(self, epoch: Epoch, book: RoundBook, t: int) -> Outcome | None:
        """Receive until round t's expected messages are in, or the round times out."""
        book.begin(t)
        deadline = self.clock() + self.options.round_timeout_s
        while not book.complete(t):
            left = deadline - self.clock()
            if left <= 0 or self.stop.is_set():
                self.status.timeouts += 1
                return None
            envs = await self.bus.areceive(min(left, RECEIVE_SLICE_S))
            outcome = self._absorb(envs, epoch, book)
            if outcome is not None:
                return outcome
        return None

    def _absorb(self, envs: list[Envelope], epoch: Epoch, book: RoundBook) -> Outcome | None:
        """File received envelopes; return REPLAN/EXCLUDED on a membership change."""
        now = self.clock()
        for k, env in enumerate(envs):
            if env.sender in self._last_heard:
                self._last_heard[env.sender] = now
            if env.kind == "status":
                _note_status(book, env.sender, env.body, epoch)
                if self.on_status is not None:
                    self.on_status(env.sender, env.body)
            elif env.kind == "state":
                outcome = self._state(env, epoch, book)
                if outcome is not None:
                    self._carry = list(envs[k:])  # the new epoch's first messages
                    return outcome
        return None

    def _state(self, env: Envelope, epoch: Epoch, book: RoundBook) -> Outcome | None:
        try:
            sm = StateMessage.from_body(env.sender, env.round, env.body)
        except (ValueError, TypeError, KeyError):
            self.malformed += 1
            return None
        verdict = self.membership.judge(sm.epoch, epoch.members)
        if verdict is Verdict.EXCLUDED:
            return Outcome.EXCLUDED
        if verdict is Verdict.FOLLOW:  # they lost someone we have not yet
            self.membership.follow(sm.epoch, env.sender)
            return Outcome.REPLAN
        if verdict is Verdict.STALE:
            self.stale_epoch += 1
        elif len(sm.message.x) != epoch.problem.dim:
            self.malformed += 1
        else:
            book.file(sm.message, final=sm.final)
        return None

    def _lose_silent(self, epoch: Epoch, book: RoundBook) -> bool:
        """Drop the members lost by now; True if there were any."""
        lost = self.membership.silent(
            epoch.members,
            self.bus.alive(),
            self._last_heard,
            self.clock(),
            neighbours=book.neighbours,
            peer_timeout_s=self.options.peer_timeout_s,
            round_timeout_s=self.options.round_timeout_s,
        )
        if not lost:
            return False
        self.membership.lose(lost)
        log.warning("UAV %d: lost members %s; re-planning", self.me, sorted(lost))
        return True

    def _report(self, epoch: Epoch, state: dsspa.NodeState, t: int) -> None:
        st = self.status
        st.round = t
        st.local_cost = state.local_cost
        self.last_x = (state.x, dsspa.node_target(state))
        st.disagreement = state.disagreement
        st.converged = state.converged
        st.rejected = self.rejections()
        committed = state.agreement.committed
        if committed is not None and not st.committed:
            st.committed = True
            st.commit_round = state.agreement.commit_round
            st.timeouts_to_commit = st.timeouts
            st.plan_digest = plan_digest(committed.plan)
            st.x = [float(v) for v in committed.x()]
            st.gdop_m = epoch.problem.gdop_m(committed.x())
            log.info(
                "UAV %d: committed plan %s at round %d (GDOP %.3f m)",
                self.me,
                st.plan_digest,
                t,
                st.gdop_m,
            )
        if t % 25 == 0:
            log.debug(
                "UAV %d: round %d cost %.6g dis %.3g",
                self.me,
                t,
                state.local_cost,
                state.disagreement,
            )


def no_commit_message(neighbours: Iterable[int], heard_at: dict[int, int], epoch: Epoch) -> str:
    """Why an epoch ran out of rounds: the neighbours whose messages were not used in the
    last window (``heard_at``: neighbour -> last round one of its messages was used) are
    the ones the graph cut this node off from."""
    window, last = epoch.schedule.window, epoch.max_rounds - 1
    silent = sorted(j for j in neighbours if last - heard_at.get(j, -1) > window)
    cut = f"; neighbours {silent} not heard in the last {window} rounds" if silent else ""
    return f"no committed plan after {epoch.max_rounds} rounds{cut}"


def _note_status(book: RoundBook, sender: int, body: dict[str, Any], epoch: Epoch) -> None:
    """A neighbour's status of this epoch tells whether it committed or left its rounds."""
    if body.get("members") == list(epoch.members):
        book.note_status(
            sender,
            committed=bool(body.get("committed")),
            finished=body.get("phase") in FINISHED_PHASES,
        )
