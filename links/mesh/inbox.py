"""The receiving edge shared by every bus: validate, apply the link model, buffer.

Transports call :meth:`Inbox.offer` from their own threads (a Zenoh callback, the memory
bus's delivery thread). ``offer`` only checks and appends to a bounded queue under a short
lock; it never blocks on the consumer and never calls the transport, as Zenoh callbacks
require. Each sender has its own queue of at most ``per_sender`` messages; when it is
full that sender's oldest message is dropped (and counted), so one member that floods
cannot push the others' messages out. An authenticated, fresh message marks its sender
heard (:meth:`Inbox.last_heard`, on the bus's clock) even when the link model then drops
it; ``beat`` messages are kept only as the latest per sender (:meth:`Inbox.latest`).
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import itertools
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from links.mesh.errors import Reason, WireError
from links.mesh.keys import MissionKeys
from links.mesh.linkmodel import LinkModel, PerfectLinks
from links.mesh.wire import VECTOR_KINDS, Envelope, ReplayGuard, WireSpec, decode


@dataclass(frozen=True, slots=True)
class InboxStats:
    """Counters of one inbox. ``bytes_received`` counts every payload, valid or not."""

    accepted: int
    overflowed: int
    from_self: int
    messages_received: int
    bytes_received: int
    filtered: int = 0


class Inbox:
    """Validated, link-filtered, bounded receive queue of one node.

    Args:
        spec: what a valid message looks like.
        node_id: the receiving node (the link model's ``receiver``; its own messages are
            ignored).
        link_model: applied to every valid message; default :class:`PerfectLinks`.
        capacity: most messages queued per sender; a sender's oldest is dropped when its
            queue is full (so at most ``capacity`` × members messages in all).
        vector_from: senders whose ``state`` messages are wanted (None: all);
            the others are dropped by key expression, before decoding (``filtered``).
        keys: the mission's key expressions (needed with ``vector_from``).
        clock: the time of :meth:`last_heard` (the node's clock).
        sticky_kinds: kinds kept as the latest message per sender instead of queued.
    """

    def __init__(
        self,
        spec: WireSpec,
        node_id: int,
        *,
        link_model: LinkModel | None = None,
        capacity: int = 1024,
        vector_from: frozenset[int] | None = None,
        keys: MissionKeys | None = None,
        clock: Callable[[], float] = time.monotonic,
        sticky_kinds: frozenset[str] = frozenset({"beat"}),
    ) -> None:
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        self._spec = spec
        self._node_id = node_id
        self._model: LinkModel = link_model if link_model is not None else PerfectLinks()
        self._per_sender = capacity
        self._queues: dict[int, deque[tuple[int, Envelope]]] = {}
        self._queued = 0
        self._order = itertools.count()
        self._clock = clock
        self._sticky = sticky_kinds
        self._latest: dict[str, dict[int, Envelope]] = {k: {} for k in sticky_kinds}
        self._cond = threading.Condition()
        self._replay = ReplayGuard()
        self._rejections = dict.fromkeys((r.value for r in Reason), 0)
        self._accepted = self._overflowed = self._from_self = 0
        self._messages = self._bytes = 0
        self._last_heard: dict[int, float] = {}
        self._closed = False
        self._vector_from = vector_from
        self._filter_kinds: frozenset[str] = VECTOR_KINDS
        self._keys = keys
        self._filtered = 0
        self._waiters: set[tuple[asyncio.AbstractEventLoop, asyncio.Event]] = set()

    # -- transport side -------------------------------------------------------------

    def check(self, payload: bytes, key_expr: str | None = None) -> Envelope:
        """Validate ``payload`` fully (wire checks, link model, replay) and count it.

        Returns the envelope without queueing it; raises :class:`WireError` if rejected.
        A message from this node itself raises ``WireError(GARBAGE)`` without counting.
        """
        with self._cond:
            self._messages += 1
            self._bytes += len(payload)
        if self._unwanted(key_expr):
            with self._cond:
                self._filtered += 1
            raise WireError(Reason.DROPPED_BY_LINK_MODEL, "not a sender this node listens to")
        try:
            env = decode(payload, self._spec, key_expr=key_expr)
        except WireError as exc:
            self._count(exc.reason)
            raise
        if env.sender == self._node_id:
            with self._cond:
                self._from_self += 1
            raise WireError(Reason.GARBAGE, "message from this node itself")
        if self._spec.key is not None and not self._replay.accept(env):
            self._count(Reason.REPLAYED)
            raise WireError(Reason.REPLAYED, f"seq {env.seq} from {env.sender} not new")
        with self._cond:  # authentic and fresh: the sender is alive, whatever follows
            self._last_heard[env.sender] = self._clock()
        # the link model shapes the rounds' traffic; an info reply answers a query
        if (
            env.kind != "info"
            and env.kind not in self._sticky
            and not self._model.accepts(env.sender, self._node_id, env.round)
        ):
            self._count(Reason.DROPPED_BY_LINK_MODEL)
            raise WireError(Reason.DROPPED_BY_LINK_MODEL, f"{env.sender}→{self._node_id}")
        with self._cond:
            self._accepted += 1
        return env

    def set_vector_from(
        self, senders: frozenset[int] | None, kinds: frozenset[str] = VECTOR_KINDS
    ) -> None:
        """Change whose messages of ``kinds`` are wanted (see the constructor)."""
        with self._cond:
            self._vector_from = None if senders is None else frozenset(senders)
            self._filter_kinds = frozenset(kinds)

    def _unwanted(self, key_expr: str | None) -> bool:
        """A message of a filtered kind from a sender outside ``vector_from`` (by its key
        alone).

        Keys that do not parse are left to :func:`decode`, which counts them as garbage.
        """
        if self._vector_from is None or key_expr is None or self._keys is None:
            return False
        try:
            kind, sender = self._keys.parse(key_expr)
        except ValueError:
            return False
        return kind in self._filter_kinds and sender not in self._vector_from

    def offer(self, payload: bytes, key_expr: str | None = None) -> Envelope | None:
        """Validate and queue ``payload``; return the envelope, or None if rejected.

        Never raises for a bad message and never blocks for long: safe in a callback.
        """
        try:
            env = self.check(payload, key_expr)
        except WireError:
            return None
        except Exception:  # a bug in a check: count it as garbage, never raise or dump
            self._count(Reason.GARBAGE)
            return None
        with self._cond:
            if self._closed:
                return None
            if env.kind in self._sticky:
                self._latest[env.kind][env.sender] = env
                return env
            queue = self._queues.get(env.sender)
            if queue is None:
                queue = self._queues[env.sender] = deque()
            if len(queue) >= self._per_sender:
                queue.popleft()
                self._queued -= 1
                self._overflowed += 1
            queue.append((next(self._order), env))
            self._queued += 1
            self._cond.notify_all()
            waiters = list(self._waiters)
        for loop, event in waiters:
            with contextlib.suppress(RuntimeError):  # that loop is closed
                loop.call_soon_threadsafe(event.set)
        return env

    @property
    def max_bytes(self) -> int:
        """The size cap of a message (``oversized`` above it)."""
        return self._spec.max_bytes

    def refuse_oversized(self, size: int) -> None:
        """Count a message the transport dropped for its size before handing it over."""
        with self._cond:
            self._messages += 1
            self._bytes += size
        self._count(Reason.OVERSIZED)

    def _count(self, reason: Reason) -> None:
        with self._cond:
            self._rejections[reason.value] += 1

    # -- consumer side --------------------------------------------------------------

    def drain(self, timeout: float, max_items: int | None = None) -> list[Envelope]:
        """Wait up to ``timeout`` s for at least one message, then return what is queued
        (at most ``max_items``, oldest first). Returns ``[]`` on timeout or close."""
        deadline = time.monotonic() + max(0.0, timeout)
        with self._cond:
            while not self._queued and not self._closed:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(left)
            return self._pop(max_items)

    async def adrain(self, timeout: float, max_items: int | None = None) -> list[Envelope]:
        """Asyncio version of :meth:`drain`; does not block the event loop."""
        loop = asyncio.get_running_loop()
        event = asyncio.Event()
        with self._cond:
            if self._queued or self._closed:
                return self._pop(max_items)
            self._waiters.add((loop, event))
        try:
            async with asyncio.timeout(max(0.0, timeout)):
                await event.wait()
        except TimeoutError:
            pass
        finally:
            with self._cond:
                self._waiters.discard((loop, event))
        with self._cond:
            return self._pop(max_items)

    def _pop(self, max_items: int | None) -> list[Envelope]:
        """The oldest ``max_items`` queued (all by default), in arrival order."""
        n = self._queued if max_items is None else min(max_items, self._queued)
        if n == self._queued:
            merged = list(heapq.merge(*self._queues.values(), key=lambda e: e[0]))
            self._queues.clear()
        else:
            merged = heapq.nsmallest(n, itertools.chain(*self._queues.values()), key=lambda e: e[0])
            for _, env in merged:
                self._queues[env.sender].popleft()
        self._queued -= n
        return [env for _, env in merged]

    def latest(self, kind: str = "beat") -> dict[int, Envelope]:
        """The latest accepted message of a sticky ``kind`` from each sender."""
        with self._cond:
            return dict(self._latest.get(kind, {}))

    def rejections(self) -> dict[str, int]:
        """Rejected messages by reason (every :class:`Reason` value is a key)."""
        with self._cond:
            return dict(self._rejections)

    def last_heard(self) -> dict[int, float]:
        """``{sender: clock time of its last authentic, fresh message}`` (even one the
        link model dropped: it still proves the sender alive)."""
        with self._cond:
            return dict(self._last_heard)

    def stats(self) -> InboxStats:
        with self._cond:
            return InboxStats(
                self._accepted,
                self._overflowed,
                self._from_self,
                self._messages,
                self._bytes,
                self._filtered,
            )

    def close(self) -> None:
        """Wake every waiter; later offers are dropped."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
            waiters = list(self._waiters)
        for loop, event in waiters:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(event.set)
