"""The transport interface a planner node uses, and its shared implementation.

A :class:`Bus` is one node's membership in the mesh of one mission::

    with ZenohBus(cfg, zenoh_config(connect=[...])) as bus:   # or MemoryNetwork().attach(cfg)
        bus.wait_for_peers(cfg.members - {cfg.node_id}, timeout=10.0)
        bus.publish("state", k, {"x": x})
        for env in bus.receive(timeout=0.2):    # validated Envelopes from the others
            ...
        bus.rejections()                         # {"garbage": 0, "forged": 2, ...}

Sending is synchronous and cheap (it hands bytes to the transport). Receiving drains a
bounded :class:`~links.mesh.inbox.Inbox` (drop-oldest ring) filled by the transport's
threads; :meth:`Bus.areceive` is the asyncio form. Members are seen through liveliness
(Zenoh liveliness tokens, or attachment to a :class:`~links.mesh.memory.MemoryNetwork`).

Errors: see :mod:`links.mesh.errors` (base :class:`~links.mesh.errors.MeshError`).
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Self

from links.mesh import identity
from links.mesh.errors import MeshClosedError, MeshConfigError, MeshTimeoutError, Reason, WireError
from links.mesh.inbox import Inbox, InboxStats
from links.mesh.keys import PUBLISHED_KINDS, MissionKeys, validate_mission, validate_node_id
from links.mesh.linkmodel import LinkModel
from links.mesh.wire import MAX_MESSAGE_BYTES, VECTOR_KINDS, Envelope, SeqCounter, WireSpec, seal


@dataclass(frozen=True, slots=True)
class MeshConfig:
    """One node's view of the mesh.

    Attributes:
        mission: mission id (see :mod:`links.mesh.keys`).
        node_id: this node's id.
        members: ids of the formation; only they may send.
        dim: length of ``body.x`` in state messages; None accepts any.
        key: pre-shared mission key (≥ 16 bytes); enables tags and replay rejection.
        link_model: applied on receipt; None means every link is up.
        inbox_capacity: messages queued per sender (its oldest dropped when full).
        observer: join without taking part (a ground station): ``node_id`` need not be a
            member and :meth:`Bus.publish` is refused.
        vector_from: senders whose messages of ``filter_kinds`` this node wants (its
            neighbours in the communication graph). The Zenoh bus subscribes to their
            keys only; any other such message that still arrives is dropped by its key
            expression before decoding and counted in ``InboxStats.filtered``, not as a
            rejection. None (default) wants every member's; an empty set none (a ground
            station watching status only).
        filter_kinds: the kinds ``vector_from`` applies to (default: state).
        max_message_bytes: longer messages are dropped at the header (``oversized``).
        clock: the clock of :meth:`Bus.last_heard` (the node's own).
        identity: this member's Ed25519 private key seed (32 bytes); it signs every
            message (:mod:`links.mesh.identity`).
        roster: ``{member: 32-byte public key}``; when set, a message must be signed by
            its sender's own key (``impersonated`` otherwise).
    """

    mission: str
    node_id: int
    members: frozenset[int]
    dim: int | None = None
    key: bytes | None = field(default=None, repr=False)
    link_model: LinkModel | None = None
    inbox_capacity: int = 64
    observer: bool = False
    vector_from: frozenset[int] | None = None
    filter_kinds: frozenset[str] = VECTOR_KINDS
    max_message_bytes: int = MAX_MESSAGE_BYTES
    clock: Callable[[], float] = field(default=time.monotonic, compare=False, repr=False)
    identity: bytes | None = field(default=None, repr=False)
    roster: Mapping[int, bytes] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        validate_mission(self.mission)
        validate_node_id(self.node_id)
        members = frozenset(self.members)
        for m in members:
            validate_node_id(m, "members")
        object.__setattr__(self, "members", members)
        if not members:
            raise MeshConfigError("members", "must not be empty")
        if not self.observer and self.node_id not in members:
            raise MeshConfigError("node_id", f"{self.node_id} is not in members")
        if self.dim is not None and (type(self.dim) is not int or self.dim < 1):
            raise MeshConfigError("dim", f"must be a positive int, got {self.dim!r}")
        if self.key is not None and (not isinstance(self.key, bytes) or len(self.key) < 16):
            raise MeshConfigError("key", "must be at least 16 bytes")
        if self.inbox_capacity < 1:
            raise MeshConfigError("inbox_capacity", "must be >= 1")
        self._check_identity()

    def _check_identity(self) -> None:
        if self.roster is None:
            if self.identity is not None:
                raise MeshConfigError("roster", "an identity needs the members' roster")
            return
        if missing := sorted(self.members - set(self.roster)):
            raise MeshConfigError("roster", f"no public key for members {missing}")
        if not self.observer:
            if self.identity is None:
                raise MeshConfigError("identity", "a member needs its identity with a roster")
            if identity.public_bytes(self.identity) != self.roster[self.node_id]:
                raise MeshConfigError(
                    "identity", f"is not the key the roster gives for {self.node_id}"
                )

    @property
    def spec(self) -> WireSpec:
        roster = None if self.roster is None else identity.roster_keys(self.roster)
        return WireSpec(
            self.mission, self.members, self.dim, self.key, self.max_message_bytes, roster
        )

    @property
    def peers(self) -> frozenset[int]:
        """The members other than this node."""
        return self.members - {self.node_id}


@dataclass(frozen=True, slots=True)
class BusStats:
    """Traffic of one bus since it opened."""

    messages_sent: int
    bytes_sent: int
    inbox: InboxStats


class ClosesOnExit:
    """``with obj:`` calls ``obj.close()`` on the way out, even after an error."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class Bus(ClosesOnExit, ABC):
    """One node's connection to the mission mesh. Subclasses implement the transport."""

    def __init__(self, config: MeshConfig) -> None:
        self.config = config
        self.keys = MissionKeys(config.mission)
        self.inbox = Inbox(
            config.spec,
            config.node_id,
            link_model=config.link_model,
            capacity=config.inbox_capacity,
            vector_from=config.vector_from,
            keys=self.keys,
            clock=config.clock,
        )
        self.inbox.set_vector_from(config.vector_from, config.filter_kinds)
        self._seq = SeqCounter()
        self._signer = None if config.identity is None else identity.private_key(config.identity)
        self._lock = threading.Condition()
        self._alive: set[int] = set()
        self._sent = self._sent_bytes = 0
        self._round = 0
        self._info: dict[str, Any] = {}
        self._closed = False

    # -- transport hooks ------------------------------------------------------------

    @abstractmethod
    def _transmit(self, kind: str, key: str, payload: bytes) -> None:
        """Send ``payload`` on ``key`` to every other node."""

    @abstractmethod
    def _query_info(self, peer: int, timeout: float) -> list[tuple[str, bytes]]:
        """Ask ``peer`` for its info; return the ``(key, payload)`` replies."""

    @abstractmethod
    def _shutdown(self) -> None:
        """Release the transport."""

    def _set_alive(self, peer: int, alive: bool) -> None:
        """Called by the transport when a liveliness token appears or disappears."""
        if peer == self.config.node_id or peer not in self.config.members:
            return
        with self._lock:
            if alive:
                self._alive.add(peer)
            else:
                self._alive.discard(peer)
            self._lock.notify_all()

    def _info_reply(self) -> bytes:
        """Wire bytes of this node's info message (kind ``info``)."""
        with self._lock:
            body, round_ = dict(self._info), self._round
        _, payload = seal(
            mission=self.config.mission,
            sender=self.config.node_id,
            kind="info",
            round=round_,
            seq=self._seq.next(),
            body=body,
            key=self.config.key,
            identity=self._signer,
        )
        return payload

    # -- public interface -----------------------------------------------------------

    def publish(
        self, kind: str, round: int, body: Mapping[str, Any], *, epoch: int = 0
    ) -> Envelope:
        """Sign and send a ``state``, ``status`` or ``beat`` message.

        Raises:
            WireError: the body holds a non-finite value or ``x`` of the wrong length.
            MeshClosedError: the bus is closed. MeshConfigError: an observer tried to publish.
        """
        self._check_open()
        if self.config.observer:
            raise MeshConfigError("observer", "an observer does not publish")
        if kind not in PUBLISHED_KINDS:
            raise MeshConfigError("kind", f"{kind!r} is not one of {PUBLISHED_KINDS}")
        if type(round) is not int or round < 0:
            raise MeshConfigError("round", f"must be an int >= 0, got {round!r}")
        env, payload = seal(
            mission=self.config.mission,
            sender=self.config.node_id,
            kind=kind,
            round=round,
            seq=self._seq.next(),
            body=body,
            key=self.config.key,
            epoch=epoch,
            identity=self._signer,
        )
        # A vector of the wrong length fails here, loudly, not silently at every receiver.
        dim = self.config.dim
        if kind in VECTOR_KINDS and dim is not None and len(env.x) != dim:
            raise WireError(Reason.BAD_VALUE, f"x has {len(env.x)} values, expected {dim}")
        if len(payload) > self.config.max_message_bytes:
            raise WireError(
                Reason.OVERSIZED, f"{len(payload)} bytes > {self.config.max_message_bytes}"
            )
        with self._lock:
            self._round = max(self._round, round)
        self._transmit(kind, self.keys.key(kind, self.config.node_id), payload)
        with self._lock:
            self._sent += 1
            self._sent_bytes += len(payload)
        return env

    def receive(self, timeout: float, *, max_items: int | None = None) -> list[Envelope]:
        """Wait up to ``timeout`` s for messages; return those queued, oldest first."""
        self._check_open()
        return self.inbox.drain(timeout, max_items)

    async def areceive(self, timeout: float, *, max_items: int | None = None) -> list[Envelope]:
        """Asyncio form of :meth:`receive`."""
        self._check_open()
        return await self.inbox.adrain(timeout, max_items)

    def alive(self) -> frozenset[int]:
        """Members (other than this node) whose liveliness is currently seen."""
        with self._lock:
            return frozenset(self._alive)

    def wait_for_peers(self, peers: Iterable[int], timeout: float) -> bool:
        """Wait until every id in ``peers`` is alive; False on timeout."""
        want = set(peers)
        deadline = time.monotonic() + timeout
        with self._lock:
            while not want <= self._alive:
                left = deadline - time.monotonic()
                if left <= 0 or self._closed:
                    return False
                self._lock.wait(left)
            return True

    def last_heard(self) -> dict[int, float]:
        """``{peer: time}`` (on ``MeshConfig.clock``) of the last authentic message.

        This, not liveliness, tells whether a member is alive: a liveliness token is not
        signed, anyone on the network can declare one.
        """
        return self.inbox.last_heard()

    def latest(self, kind: str = "beat") -> dict[int, Envelope]:
        """The latest ``beat`` (a kind kept, not queued) accepted from each member."""
        return self.inbox.latest(kind)

    def set_info(self, body: Mapping[str, Any]) -> None:
        """Set what this node answers to :meth:`get_info` (a JSON object, finite values)."""
        with self._lock:
            self._info = dict(body)

    def get_info(self, peer: int, timeout: float = 2.0) -> dict[str, Any]:
        """Ask ``peer`` for its node info.

        Raises:
            MeshTimeoutError: no valid answer within ``timeout`` s (bad replies are counted).
        """
        self._check_open()
        for key, payload in self._query_info(peer, timeout):
            try:
                env = self.inbox.check(payload, key)
            except WireError:
                continue
            if env.kind == "info" and env.sender == peer:
                return env.body
        raise MeshTimeoutError(f"no info from node {peer} within {timeout} s")

    def listen_to(self, senders: Iterable[int] | None, kinds: Iterable[str] = VECTOR_KINDS) -> None:
        """Want messages of ``kinds`` only from ``senders`` from now on (None: from all).

        The others are dropped by key before decoding: a node hears its communication
        graph's neighbours, not the whole mesh, and pays for decoding only theirs.
        """
        self.inbox.set_vector_from(
            None if senders is None else frozenset(senders), frozenset(kinds)
        )

    def subscribe_sensor(self, key: str, callback: Callable[[bytes], None]) -> None:
        """Hand every payload put on ``key`` to ``callback`` (from a transport thread).

        For a sensor on board that publishes on this node's own session, outside the
        mission's keys (:mod:`links.mesh.sensor`): the payloads are not the mesh's wire
        messages and are not authenticated; the callback validates them.
        """
        raise MeshConfigError("subscribe_sensor", f"{type(self).__name__} has no sensor input")

    def rejections(self) -> dict[str, int]:
        """Rejected messages by reason; every reason is present (0 if none)."""
        return self.inbox.rejections()

    def stats(self) -> BusStats:
        with self._lock:
            return BusStats(self._sent, self._sent_bytes, self.inbox.stats())

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Leave the mesh; idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._lock.notify_all()
        self.inbox.close()
        self._shutdown()

    def _check_open(self) -> None:
        if self._closed:
            raise MeshClosedError("the bus is closed")
