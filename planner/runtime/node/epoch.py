"""One epoch of a node's DSSPA rounds over the mesh.

The round rules are :class:`planner.runtime.rounds.RoundBook`'s, the simulation's own;
this module adds only what a real node needs around them: publishing, receiving with a
round timeout, telling members lost and epochs changed, pacing, and reporting.

Round t ≥ 1: publish the round t − 1 message, wait (up to the round timeout) until the
book has every expected round t − 1 message, re-plan if a member is lost, pace, step on
the book's inbox. Once committed and every neighbour has committed, send a last message
marked final and leave.

An epoch is told apart by its number (in every message's header) and its member list
(in the state message's body): :class:`~.membership.Membership` judges both. Messages of
a later epoch of the same members (a re-plan a neighbour started first) are held, at
most eight per member (:mod:`.ahead`), and read when this node starts that epoch.
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from enum import Enum
from typing import Any

import numpy as np

from links.mesh.bus import Bus
from links.mesh.wire import Envelope
from planner.assemble import Epoch
from planner.core import dsspa, validation
from planner.core.message import StateMessage, decode_members
from planner.errors import PlannerError
from planner.runtime.node.ahead import AheadMessages
from planner.runtime.node.membership import Membership, Verdict
from planner.runtime.node.mesh import LISTENED_KINDS, ScheduleLinks, publish_state
from planner.runtime.node.options import NodeOptions
from planner.runtime.node.proposals import ProposalSeals
from planner.runtime.node.roundreport import no_commit_message, note_status, record_round
from planner.runtime.node.status import NodeStatus
from planner.runtime.node.timing import pause
from planner.runtime.rounds import RoundBook

log = logging.getLogger("parallax.node")

RECEIVE_SLICE_S = 0.05
"""Longest single wait for messages (the stop event is looked at in between)."""
HELD_MESSAGES = 256
"""Most messages of a smaller, not yet confirmed epoch kept for when it is confirmed."""


class Outcome(Enum):
    """How an epoch ended."""

    COMMITTED = "committed"
    REPLAN = "replan"
    EXCLUDED = "excluded"
    STOPPED = "stopped"
    ABANDONED = "abandoned"  # told to (``EpochRunner.abandon``): a re-plan refused


class EpochRunner:
    """Runs a node's epochs, one at a time, and keeps what outlives them.

    Attributes:
        commit_state: the DSSPA state at this node's commit (of the last epoch).
        epoch: the epoch being run (or last run).
        last_x: this node's copy and target estimate after its last step.
        malformed, stale_epoch: state messages refused by the node (counted in status).
        unconfirmed_epoch: state messages of a smaller member list that this node could
            not (yet) confirm: held, and followed only once their lost members are.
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
        self.seals = (
            None
            if options.identity is None or options.roster is None
            else ProposalSeals(bus.config.mission, self.me, options.identity, options.roster)
        )
        self.commit_state: dsspa.NodeState | None = None
        self.epoch: Epoch | None = None
        self.last_x: tuple[np.ndarray, np.ndarray] | None = None
        self.malformed = 0
        self.stale_epoch = 0
        self.unconfirmed_epoch = 0
        self.too_early = 0  # of the epochs before this one
        self.replan_refused = 0  # leader's announcements refused (the closed loop's)
        self._plan_rejected: dict[str, int] = {}  # of the epochs before this one
        self._plan_now: Mapping[str, int] = {}
        self._book: RoundBook | None = None
        self._carry: list[Envelope] = []
        self._held: deque[Envelope] = deque(maxlen=HELD_MESSAGES)
        self.ahead = AheadMessages(membership)
        self._views: dict[int, tuple[int, ...]] = {}
        self._since = 0.0
        self.on_status: Callable[[int, dict[str, Any]], None] | None = None
        """Also told every status heard (the closed loop's estimate consensus)."""
        self.abandon: Callable[[], str | None] | None = None
        """Asked while an epoch runs: a reason to abandon it (a re-plan refused), or None."""

    def rejections(self) -> dict[str, int]:
        """The mesh's rejections and the node's own."""
        out = dict(self.bus.rejections())
        out["malformed_body"] = self.malformed
        out["stale_epoch"] = self.stale_epoch
        out["unconfirmed_epoch"] = self.unconfirmed_epoch
        out["plan_signature"] = 0 if self.seals is None else self.seals.rejected
        out["too_early"] = self.too_early + (0 if self._book is None else self._book.too_early)
        out["replan_refused"] = self.replan_refused
        for reason in validation.REASONS:  # proposals refused by the checks, all epochs
            got = self._plan_rejected.get(reason, 0) + self._plan_now.get(reason, 0)
            out[f"plan_{reason}"] = got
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
            if self._abandoned():
                return Outcome.ABANDONED
            publish_state(self.bus, self.status, epoch, msg, seals=self.seals)
            started = self.clock()
            outcome = await self._gather(epoch, book, t)
            if outcome is not None:
                return outcome
            if self.stop.is_set():  # peers that stop too fall silent: no re-plan now
                return Outcome.STOPPED
            if self._lose_silent(epoch, book) or self._take_back():
                self._carry = list(self._held)
                return Outcome.REPLAN
            left = self.options.round_period_s - (self.clock() - started)
            if left > 0 and await pause(self.stop, left):
                return Outcome.STOPPED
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
                publish_state(self.bus, self.status, epoch, msg, final=True, seals=self.seals)
                return Outcome.COMMITTED
        raise PlannerError(no_commit_message(book.neighbours, heard_at, epoch))

    def _begin(self, epoch: Epoch) -> RoundBook:
        me, st = self.me, self.status
        st.phase = "planning"
        st.epoch = epoch.number
        st.members = list(epoch.members)
        st.history.clear()  # the rounds of another problem
        if st.committed:  # a member was lost after this node had committed
            st.forget_commit()
        log.info("UAV %d: epoch %d with members %s", me, epoch.number, list(epoch.members))
        self.epoch = epoch
        self.commit_state = None
        self.last_x = None  # of another problem
        self.links.follow(epoch.schedule)
        neighbours = [j for j in epoch.schedule.neighbours(me) if j in epoch.members]
        self.bus.listen_to(neighbours, LISTENED_KINDS)  # new neighbours after a re-plan
        self._since = self.clock()
        self._held.clear()
        self._views = {}
        if self._book is not None:
            self.too_early += self._book.too_early
        for reason, n in self._plan_now.items():
            self._plan_rejected[reason] = self._plan_rejected.get(reason, 0) + n
        self._plan_now = {}
        self._book = RoundBook(me, neighbours, epoch.schedule)
        self._carry.extend(self.ahead.take(epoch.number))
        return self._book

    def hold(self, env: Envelope) -> None:
        """Keep a state message of a later epoch than this node's (bounded per member)."""
        self.ahead.hold(env)

    def _abandoned(self) -> bool:
        why = None if self.abandon is None else self.abandon()
        if why is not None:
            log.warning("UAV %d: epoch %d abandoned: %s", self.me, self.status.epoch, why)
        return why is not None

    async def _gather(self, epoch: Epoch, book: RoundBook, t: int) -> Outcome | None:
        """Receive until round t's expected messages are in, or the round times out."""
        book.begin(t)
        deadline = self.clock() + self.options.round_timeout_s
        while not book.complete(t):
            if self.stop.is_set():
                return Outcome.STOPPED
            if self._abandoned():
                return Outcome.ABANDONED
            left = deadline - self.clock()
            if left <= 0:
                self.status.timeouts += 1
                return None
            envs = await self.bus.areceive(min(left, RECEIVE_SLICE_S))
            outcome = self._absorb(envs, epoch, book)
            if outcome is None and self._held and self._lose_silent(epoch, book):
                self._carry = list(self._held)  # the smaller epoch held is confirmed now
                outcome = Outcome.REPLAN
            if outcome is None and self._take_back():
                outcome = Outcome.REPLAN
            if outcome is not None:
                return outcome
        return None

    def _absorb(self, envs: list[Envelope], epoch: Epoch, book: RoundBook) -> Outcome | None:
        """File received envelopes; return REPLAN/EXCLUDED on a membership change."""
        for k, env in enumerate(envs):
            if env.kind == "status":
                note_status(book, env.sender, env.body, epoch)
                if self.on_status is not None:
                    self.on_status(env.sender, env.body)
            elif env.kind == "state":
                outcome = self._state(env, epoch, book)
                if outcome is not None:
                    rest = envs[k + 1 :] if outcome is Outcome.REPLAN else envs[k:]
                    self._carry = [*self._held, *rest]  # the new epoch's first messages
                    return outcome
        return None

    def _state(self, env: Envelope, epoch: Epoch, book: RoundBook) -> Outcome | None:
        try:
            sm = StateMessage.from_body(
                env.sender, env.round, self._unseal(env.body), max_members=self._formation
            )
        except (ValueError, TypeError, KeyError):
            self.malformed += 1
            return None
        verdict = self.membership.judge(sm.epoch, epoch.members, env.epoch, epoch.number)
        if verdict is Verdict.AHEAD:  # a re-plan it started before this node
            self.hold(env)
            return None
        if verdict is not Verdict.SAME:
            self._views[env.sender] = sm.epoch
        if verdict is Verdict.EXCLUDED:
            if self.me in self.membership.reported_lost(epoch.members, self._all_views()):
                return Outcome.EXCLUDED
            self.unconfirmed_epoch += 1
            return None
        if verdict is Verdict.FOLLOW:  # they lost someone: follow once confirmed here too
            self._held.append(env)
            if self._lose_silent(epoch, book):
                return Outcome.REPLAN
            self.unconfirmed_epoch += 1
            return None
        if verdict is Verdict.STALE:
            self.stale_epoch += 1
        elif len(sm.message.x) != epoch.problem.dim:
            self.malformed += 1
        else:
            book.file(sm.message, final=sm.final)
        return None

    def _all_views(self) -> dict[int, tuple[int, ...]]:
        """Each member's member list: its latest heartbeat, or a later state message."""
        views: dict[int, tuple[int, ...]] = {}
        for sender, env in self.bus.latest("beat").items():
            members = env.body.get("members")
            if isinstance(members, list) and all(type(m) is int for m in members):
                views[sender] = tuple(members)
        views.update(self._views)
        return views

    def _unseal(self, body: dict[str, Any]) -> dict[str, Any]:
        """The body with its proposal's signature checked (against the member list the
        message names) and taken off; without identities, the body as it is."""
        if self.seals is None:
            return body
        try:
            members = decode_members(body.get("epoch"), self._formation)
        except ValueError:
            return body  # the body's reader refuses it
        return self.seals.open(body, members)

    @property
    def _formation(self) -> int:
        """The formation's size: the most members a state message's epoch may name."""
        return len(self.bus.config.members)

    def lost_now(
        self, members: tuple[int, ...], neighbours: Iterable[int], since: float
    ) -> tuple[set[int], set[int]]:
        """The members lost by now: (silent here since ``since``, reported lost by a
        majority); the membership rules, also between epochs (the closed loop)."""
        silent = self.membership.silent(
            members,
            self.bus.alive(),
            self.bus.last_heard(),
            self.clock(),
            neighbours=neighbours,
            peer_timeout_s=self.options.peer_timeout_s,
            round_timeout_s=self.options.round_timeout_s,
            since=since,
        )
        return silent, self.membership.reported_lost(members, self._all_views()) - {self.me}

    def _lose_silent(self, epoch: Epoch, book: RoundBook) -> bool:
        """Drop the members lost by now (silent here, or reported lost by a majority);
        True if there were any."""
        silent, reported = self.lost_now(epoch.members, book.neighbours, self._since)
        lost = silent | reported
        if not lost:
            return False
        self.membership.lose(lost)
        how = "silent" if not reported - silent else "reported lost by a majority"
        log.warning("UAV %d: lost members %s (%s); re-planning", self.me, sorted(lost), how)
        return True

    def _take_back(self) -> bool:
        """Take back the members started again that say they rejoin (or lose them, taken
        back too often); True if the members changed."""
        found, gone = self.membership.rejoining(
            self.bus.latest("beat"),
            self.bus.last_heard(),
            self.clock(),
            self.options.peer_timeout_s,
        )
        if gone:
            self.membership.lose(gone)
            log.warning("UAV %d: members %s started again too often: lost", self.me, sorted(gone))
        if found:
            self.membership.take_back(found)
            log.warning("UAV %d: members %s rejoin; re-planning with them", self.me, sorted(found))
        return bool(found or gone)

    def _report(self, epoch: Epoch, state: dsspa.NodeState, t: int) -> None:
        self._plan_now = state.agreement.rejected
        self.last_x = (state.x, dsspa.node_target(state))
        record_round(self.me, self.status, epoch, state, t, self.rejections())
