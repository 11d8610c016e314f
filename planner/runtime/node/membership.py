"""Who is in the formation: joining, losing a member, following a peer's smaller epoch.

An *epoch* is one planning attempt over a fixed member set. Its identity is its number
and its member list together: the number is the count of members lost plus the number of
the last re-plan started (the leader's announcement, :mod:`.loop`), so it grows strictly
with every loss and every re-plan, and every node that has lost the same members and
started the same re-plan numbers it the same; the first plan's epochs are numbered by
their losses alone. The number travels in every message's header, the member list in
the state message's body. Whether a member is alive is judged
from its authentic messages alone (its signed heartbeats, ``beat``, arrive every status
period even between rounds): a member this node has not heard from past the peer timeout
is lost (a neighbour, whose messages the rounds wait for, or a member whose liveliness
token is gone, past the shorter of the peer and round timeouts). A liveliness token is
not signed, so its presence never keeps a member in; its absence only shortens the wait.

A member list shrinks only by members this node has itself found silent, or that a
majority of the epoch's members report lost (their heartbeats and state messages name
their member lists). A state message whose member list is a strict subset of this node's
is followed once each member it leaves out is so confirmed; until then it is held. One
that leaves this node out excludes it only when a majority says so; any other list is
stale.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Iterable, Mapping
from enum import Enum

from links.mesh.bus import Bus
from planner.errors import PlannerError
from planner.runtime.node.timing import pause

log = logging.getLogger("parallax.node")

JOIN_POLL_S = 0.02
"""How often liveliness is looked at while joining."""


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
        self.replans = 0
        """The number of the last re-plan started (announced by the leader)."""

    @property
    def epoch_number(self) -> int:
        """The number of the epoch of the current members: members lost so far plus the
        last re-plan's number."""
        return len(self.all) - len(self.members) + self.replans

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
        self.lost |= lost
        self.members = tuple(j for j in self.members if j not in lost)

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
