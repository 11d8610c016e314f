"""Who is in the formation: joining, losing a member, following a peer's smaller epoch.

An *epoch* is one planning attempt over a fixed member set; its number is the count of
members lost, so every survivor numbers it the same. A member whose liveliness token is
gone and that has been silent past the peer timeout is lost (a neighbour, whose messages
the rounds wait for, past the shorter of the peer and round timeouts). A state message
whose member list is a strict subset of this node's is followed at once (that peer lost
someone first); one that leaves this node out excludes it; any other list is stale.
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

    @property
    def epoch_number(self) -> int:
        """The number of the epoch of the current members (members lost so far)."""
        return len(self.all) - len(self.members)

    def judge(self, theirs: Iterable[int], ours: tuple[int, ...]) -> Verdict:
        """Compare a message's member list with the epoch's (``ours``)."""
        theirs = tuple(theirs)
        if theirs == ours:
            return Verdict.SAME
        if set(theirs) < set(ours):
            return Verdict.FOLLOW if self.me in theirs else Verdict.EXCLUDED
        return Verdict.STALE

    def follow(self, theirs: Iterable[int], sender: int) -> None:
        """Adopt a peer's smaller member list."""
        theirs = set(theirs)
        dropped = set(self.members) - theirs
        self.lose(dropped)
        log.warning(
            "UAV %d: peer %d re-planned without %s; following", self.me, sender, sorted(dropped)
        )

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
    ) -> set[int]:
        """The members lost now: no liveliness, and silent past their timeout."""
        near = set(neighbours)
        short = min(peer_timeout_s, round_timeout_s)

        def limit(j: int) -> float:
            return short if j in near else peer_timeout_s

        return {
            j
            for j in members
            if j != self.me and j not in alive and now - last_heard.get(j, now) > limit(j)
        }


async def join(
    bus: Bus,
    peers: frozenset[int],
    timeout_s: float,
    clock: Callable[[], float],
    stop: asyncio.Event,
) -> bool:
    """Wait until every peer's liveliness is seen; False if stopped first.

    Raises:
        PlannerError: some peers did not join within ``timeout_s``.
    """
    deadline = clock() + timeout_s
    while not stop.is_set():
        if peers <= bus.alive():
            return True
        if clock() > deadline:
            missing = sorted(peers - bus.alive())
            raise PlannerError(f"members {missing} did not join within {timeout_s} s")
        await pause(stop, JOIN_POLL_S)
    return False
