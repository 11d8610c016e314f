"""State messages of a later epoch than this node's: a re-plan (or a rejoin's epoch) a
neighbour started first. Held, the newest :data:`FUTURE_PER_SENDER` per member, until
this node starts that epoch (:class:`~.epoch.EpochRunner` reads them then)."""

from __future__ import annotations

from collections import deque

from links.mesh.wire import Envelope
from planner.runtime.node.membership import Membership

FUTURE_PER_SENDER = 8
"""Most messages of a later epoch kept per member, the newest: a neighbour waits a round
timeout for this node's message of each round, so a few rounds at most are sent before
this node starts."""


class AheadMessages:
    """The held messages of later epochs, by sender (members only, bounded each)."""

    def __init__(self, membership: Membership) -> None:
        self.membership = membership
        self._by_sender: dict[int, deque[Envelope]] = {}

    def hold(self, env: Envelope) -> None:
        """Keep a state message of a later epoch than this node's."""
        if env.kind != "state" or env.sender not in self.membership.members:
            return
        if env.epoch <= self.membership.epoch_number:
            return
        self._by_sender.setdefault(env.sender, deque(maxlen=FUTURE_PER_SENDER)).append(env)

    def take(self, number: int) -> list[Envelope]:
        """The held messages of epoch ``number``; those of later epochs stay held."""
        taken: list[Envelope] = []
        for sender in list(self._by_sender):
            queue = self._by_sender[sender]
            taken.extend(e for e in queue if e.epoch == number)
            later = [e for e in queue if e.epoch > number]
            if later:
                self._by_sender[sender] = deque(later, maxlen=FUTURE_PER_SENDER)
            else:
                del self._by_sender[sender]
        return taken

    def held(self, sender: int) -> int:
        """How many messages of ``sender`` are held."""
        return len(self._by_sender.get(sender, ()))
