"""One node's rounds: which messages it waits for, which it absorbs, when it may leave.

The delivery rules of DSSPA rounds, shared by the in-process simulation
(:mod:`planner.runtime.simulate`) and the onboard node (:mod:`planner.runtime.node`), so
that both deliver the same messages to the same step. Pure: no clocks, no I/O. The
simulation hands each node the messages :meth:`RoundBook.expected` names; the node waits
for them over the mesh (whose link model drops the others) until
:meth:`RoundBook.complete` or a timeout.

Rules, for receiver i in round t ≥ 1 (round 0 absorbs nothing):

- *expected*: the neighbours j that have not finished, were alive in round t − 1, and
  whose round t − 1 message the schedule delivers to i;
- *inbox*: the newest message of each sender stamped before t, in sender order (a late
  message of an earlier round counts if nothing newer came);
- *complete*: every expected sender's round t − 1 message is in;
- a neighbour has *committed* once one of its messages (or statuses) says so, and has
  *finished* once its last message, marked final, or its status says it left its rounds;
- *done*: every neighbour has committed or finished; a committed node then sends one
  last message marked final and steps no more;
- *bounded*: a message stamped more than :data:`FUTURE_WINDOW` rounds after the round
  being waited for is dropped (and counted): an honest neighbour is never that far
  ahead, and the book holds at most a window of rounds whatever a sender stamps.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from typing import Any

from planner.core import graphs
from planner.core.message import Message

FUTURE_WINDOW = 16
"""Rounds ahead of the current one whose messages are kept."""


class RoundBook:
    """Receiver ``me``'s messages of one epoch, by round and sender.

    Args:
        me: the receiver.
        neighbours: its neighbours in the epoch's base graph.
        schedule: the epoch's schedule (link model and kills).
    """

    __slots__ = (
        "_expected",
        "_pending",
        "_round",
        "committed",
        "finished",
        "me",
        "neighbours",
        "schedule",
        "too_early",
    )

    def __init__(self, me: int, neighbours: Iterable[int], schedule: graphs.Schedule) -> None:
        self.me = me
        self.neighbours = tuple(sorted(neighbours))
        self.schedule = schedule
        self.committed: set[int] = set()
        self.finished: set[int] = set()
        self._pending: dict[int, dict[int, Message]] = {}
        self._expected: frozenset[int] = frozenset()
        self._round: int | None = None  # set by begin(); the simulation never needs it
        self.too_early = 0

    def expected(self, t: int) -> set[int]:
        """The senders whose round ``t − 1`` message round ``t`` waits for."""
        if t <= 0:
            return set()
        me, delivers, finished, r = self.me, self.schedule.delivers, self.finished, t - 1
        # delivers() is False for a sender (or receiver) killed by round t − 1
        return {j for j in self.neighbours if j not in finished and delivers(j, me, r)}

    def begin(self, t: int) -> frozenset[int]:
        """Start waiting for round ``t``: fix and return its expected senders."""
        self._round = t
        self._expected = frozenset(self.expected(t))
        return self._expected

    def complete(self, t: int) -> bool:
        """True once every sender :meth:`begin` fixed for round ``t`` has been heard."""
        got = self._pending.get(t - 1, {})
        return all(j in got for j in self._expected)

    def file(self, message: Message, *, final: bool = False) -> None:
        """Keep a received message (a later copy of the same round replaces it); one
        stamped beyond the window is dropped and counted in ``too_early``."""
        if self._round is not None and message.round > self._round + FUTURE_WINDOW:
            self.too_early += 1
            return
        held = self._pending.get(message.round)
        if held is None:
            held = self._pending[message.round] = {}
        held[message.sender] = message
        if message.committed:
            self.committed.add(message.sender)
            if final:
                self.finished.add(message.sender)

    def note_status(self, sender: int, *, committed: bool, finished: bool) -> None:
        """What a neighbour's status says about its epoch (same member list only)."""
        if committed:
            self.committed.add(sender)
            if finished:
                self.finished.add(sender)

    def inbox(self, t: int) -> list[Message]:
        """The newest message of each sender stamped before ``t``, in sender order.

        The rounds it consumed are forgotten.
        """
        pending = self._pending
        if len(pending) == 1:  # the usual case: only round t − 1 is held
            rnd = next(iter(pending))
            if rnd >= t:
                return []
            got = pending.pop(rnd)
            return [got[j] for j in sorted(got)]
        newest: dict[int, Message] = {}
        for rnd in sorted(r for r in pending if r < t):
            newest.update(pending.pop(rnd))
        return [newest[j] for j in sorted(newest)]

    def done(self) -> bool:
        """True once every neighbour is known to have committed (or finished)."""
        known = self.committed | self.finished
        return all(j in known for j in self.neighbours)


def body_size(body: Mapping[str, Any]) -> int:
    """Bytes of a message body in compact JSON: what the node and the simulation count."""
    return len(json.dumps(body, separators=(",", ":")))
