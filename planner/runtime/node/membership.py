"""Who is in the formation: joining, losing a member, following a peer's smaller epoch.

An *epoch* is one planning attempt over a fixed member set. Its identity is its number
and its member list together: the number counts the membership's changes (each member
lost, each member taken back) plus the number of the last re-plan started (the leader's
announcement, :mod:`.loop`), so it grows strictly with every loss, rejoin and re-plan,
and every node that has seen the same changes and started the same re-plan numbers it
the same; without rejoins and re-plans it is the count of members lost. The number
travels in every message's header, the member list in the state message's body.

Whether a member is alive is judged from its authentic messages alone (its signed
heartbeats, ``beat``, arrive every status period even between rounds): a member this
node has not heard from past the peer timeout is lost (a neighbour, whose messages the
rounds wait for, or a member whose liveliness token is gone, past the shorter of the
peer and round timeouts). A liveliness token is not signed, so its presence never keeps
a member in; its absence only shortens the wait.

A member list shrinks only by members this node has itself found silent, or that a
majority of the epoch's members report lost (their heartbeats and state messages name
their member lists). A state message whose member list is a strict subset of this node's
is followed once each member it leaves out is so confirmed; until then it is held. One
that leaves this node out excludes it only when a majority says so; any other list is
stale.

A member grows back only by a member that says so itself: a member started again while
its formation plans announces itself ``rejoining`` in its signed heartbeat; every node
that hears it (fresh, past the peer timeout at most) takes it back: two changes if it
had not lost it yet (its old life is lost, its new one joins), one if it had, so both
number the new epoch alike. At most :data:`REJOINS_PER_MEMBER` times per member, so
that a member announcing itself again and again cannot keep the formation restarting;
beyond that a rejoining member is lost at once (its rounds are gone, by its own word).
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable, Iterable, Mapping
from enum import Enum
from typing import Any

from links.mesh.bus import Bus
from planner.errors import PlannerError
from planner.runtime.node.timing import pause

log = logging.getLogger("parallax.node")

JOIN_POLL_S = 0.02
"""How often liveliness is looked at while joining."""
REJOINING = "rejoining"
"""The phase (in its heartbeat) of a member started again that asks to be taken back."""
REJOINS_PER_MEMBER = 3
"""How many times a member is taken back at most."""


class Verdict(Enum):
    """What a state message's member list means to this node."""

    SAME = "same"
    AHEAD = "ahead"  # the same members, a later number: a re-plan not started here yet
    FOLLOW = "follow"
    EXCLUDED = "excluded"
    STALE = "stale"


class Membership:
    """The node's current member set and the members it has lost."""

    def __init__(self, me: int, members: Iterable[int]) -> None:
        self.me = me
        self.all = tuple(sorted(members))
        self.members = self.all
        self.lost: set[int] = set()
        self.changes = 0
        """Members lost and members taken back so far (the epoch number's first part)."""
        self.rejoins: dict[int, int] = {}  # member -> times taken back
        self._rejoining: set[int] = set()  # taken back, still saying it rejoins
        self.replans = 0
        """The number of the last re-plan started (announced by the leader)."""

    @property
    def epoch_number(self) -> int:
        """The number of the epoch of the current members: the membership's changes so
        far (members lost, members taken back) plus the last re-plan's number."""
        return self.changes + self.replans

    def start_replan(self, number: int) -> None:
        """Re-plan ``number`` is started (or refused): the epochs count it from now on."""
        self.replans = max(self.replans, number)

    def judge(
        self,
        theirs: Iterable[int],
        ours: tuple[int, ...],
        their_number: int | None = None,
        our_number: int | None = None,
    ) -> Verdict:
        """Compare a message's epoch (member list and number) with this node's (``ours``).

        The same members under a later number are a re-plan this node has not started
        (``AHEAD``), under an earlier one an old epoch (``STALE``). Without numbers only
        the member lists are compared.
        """
        theirs = tuple(theirs)
        numbered = their_number is not None and our_number is not None
        if theirs == ours:
            if not numbered or their_number == our_number:
                return Verdict.SAME
            assert their_number is not None and our_number is not None
            return Verdict.AHEAD if their_number > our_number else Verdict.STALE
        if set(theirs) < set(ours):
            if numbered and their_number < our_number:  # type: ignore[operator]
                return Verdict.STALE  # a smaller epoch of an earlier re-plan
            return Verdict.FOLLOW if self.me in theirs else Verdict.EXCLUDED
        return Verdict.STALE

    def lose(self, lost: Iterable[int]) -> None:
        """Remove members from the formation."""
        lost = set(lost)
        self.changes += sum(1 for j in self.members if j in lost)
        self.lost |= lost
        self.members = tuple(j for j in self.members if j not in lost)

    def rejoining(
        self,
        beats: Mapping[int, Any],
        last_heard: Mapping[int, float],
        now: float,
        peer_timeout_s: float,
    ) -> tuple[set[int], set[int]]:
        """The members whose latest heartbeat (fresh) says they rejoin and that this node
        has not taken back yet for that life: (to take back, lost: taken back too often
        already; their rounds are gone, by their own word)."""
        found: set[int] = set()
        gone: set[int] = set()
        for j in self.all:
            env = beats.get(j)
            phase = None if env is None else env.body.get("phase")
            if j == self.me or phase != REJOINING:
                self._rejoining.discard(j)  # a later restart may rejoin again
                continue
            fresh = now - last_heard.get(j, -math.inf) <= peer_timeout_s
            if not fresh or j in self._rejoining:
                continue
            if self.rejoins.get(j, 0) < REJOINS_PER_MEMBER:
                found.add(j)
            elif j in self.members:
                gone.add(j)
        return found, gone

    def take_back(self, members: Iterable[int]) -> None:
        """Members started again that rejoin: they are members again (see the module)."""
        for j in members:
            self.changes += 2 if j in self.members else 1
            self.lost.discard(j)
            self.rejoins[j] = self.rejoins.get(j, 0) + 1
            self._rejoining.add(j)
        self.members = tuple(sorted({*self.members, *members}))

    def adopt(self, members: Iterable[int], number: int) -> None:
        """A node started again takes the epoch its formation took it back into."""
        self.members = tuple(sorted(members))
        self.lost = set(self.all) - set(self.members)
        self.changes = number - self.replans

    def silent(
        self,
        members: Iterable[int],
        alive: frozenset[int],
        last_heard: Mapping[int, float],
        now: float,
        *,
        neighbours: Iterable[int],
        peer_timeout_s: float,
        round_timeout_s: float,
        since: float | None = None,
    ) -> set[int]:
        """The members this node itself has not heard from past their timeout.

        ``last_heard`` holds the times of authentic messages; silence counts from
        ``since`` (the epoch's start, default ``now``) at the earliest, as every member
        may be busy building the epoch. ``alive`` (liveliness tokens) only shortens the
        wait for a member whose token is gone.
        """
        near = set(neighbours)
        short = min(peer_timeout_s, round_timeout_s)

        def limit(j: int) -> float:
            return short if j in near or j not in alive else peer_timeout_s

        def quiet_since(j: int) -> float:
            heard = last_heard.get(j, now if since is None else since)
            return heard if since is None else max(heard, since)

        return {j for j in members if j != self.me and now - quiet_since(j) > limit(j)}

    @staticmethod
    def reported_lost(members: tuple[int, ...], views: Mapping[int, Iterable[int]]) -> set[int]:
        """Members that more than half of ``members`` report lost.

        ``views`` holds each member's own member list, as its latest heartbeat or state
        message says; a member's view of itself does not count.
        """
        sets = {m: frozenset(v) for m, v in views.items() if m in members}
        return {
            j
            for j in members
            if sum(1 for m, v in sets.items() if m != j and j not in v) * 2 > len(members)
        }


async def join(
    bus: Bus,
    peers: frozenset[int],
    timeout_s: float,
    clock: Callable[[], float],
    stop: asyncio.Event,
    interrupt: Callable[[], bool] | None = None,
) -> bool:
    """Wait until a signed heartbeat of every peer has arrived; False if stopped first,
    or as soon as ``interrupt()`` says so (it sees the heartbeats as they come).

    Raises:
        PlannerError: some peers did not join within ``timeout_s``.
    """
    deadline = clock() + timeout_s
    while not stop.is_set():
        if interrupt is not None and interrupt():
            return False
        heard = set(bus.latest("beat"))
        if peers <= heard:
            return True
        if clock() > deadline:
            missing = sorted(peers - heard)
            raise PlannerError(f"members {missing} did not join within {timeout_s} s")
        await pause(stop, JOIN_POLL_S)
    return False
