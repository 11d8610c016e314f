"""The mesh over eclipse-zenoh (1.x) peer sessions.

:func:`zenoh_config` builds the session configuration. Its defaults keep everything on
loopback: peer mode, multicast scouting off, listening on ``tcp/127.0.0.1:0`` (any free
port; gossip advertises the bound one) and connecting only to the endpoints given, which
must be loopback unless ``allow_non_loopback=True``. For the field, pass the radio
addresses with ``allow_non_loopback=True`` or a JSON5 file with ``config_file=``; a file
is taken as written, except that keys it leaves unset get the safe defaults above.

:class:`ZenohBus` declares, in this order: a callback subscriber on
``parallax/<mission>/**`` restricted to remote origin (a node never hears itself) — or,
with ``MeshConfig.vector_from``, one per wanted sender and kind plus ``<kind>/*`` for the
other kinds, so that Zenoh does not even deliver a non-neighbour's consensus traffic — the
liveliness subscriber (with history) on ``.../alive/*``, the info queryable, one
publisher per published kind, and last its own liveliness token, so that a peer that sees
the token already has this node's subscriber. Callbacks only hand bytes to the
:class:`~links.mesh.inbox.Inbox` (parse, check, append to a ring); the queryable answers
from a callback with a message built in memory, which is the pattern Zenoh intends.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import zenoh

from links.mesh.bus import Bus, MeshConfig
from links.mesh.endpoints import ENDPOINT_RE as _ENDPOINT_RE
from links.mesh.endpoints import is_loopback_endpoint
from links.mesh.errors import MeshConfigError, MeshError
from links.mesh.keys import PUBLISHED_KINDS
from links.mesh.wire import MAX_MESSAGE_BYTES, VECTOR_KINDS

log = logging.getLogger(__name__)

LOOPBACK_LISTEN = "tcp/127.0.0.1:0"
ZENOH_MAX_MESSAGE_BYTES = 4 * MAX_MESSAGE_BYTES
"""The largest message Zenoh reassembles (its default is 1 GiB); the wire's own cap is
checked again on every payload, before it is copied."""


def _check_endpoints(field: str, endpoints: Sequence[str], allow_non_loopback: bool) -> list[str]:
    out = []
    for i, ep in enumerate(endpoints):
        if not isinstance(ep, str) or _ENDPOINT_RE.fullmatch(ep) is None:
            raise MeshConfigError(f"{field}[{i}]", f"{ep!r} is not <proto>/<host>:<port>")
        if not allow_non_loopback and not is_loopback_endpoint(ep):
            raise MeshConfigError(
                f"{field}[{i}]",
                f"{ep!r} is not a loopback address; pass allow_non_loopback=True for the field",
            )
        out.append(ep)
    return out


def _unset(conf: zenoh.Config, key: str) -> bool:
    """True if ``key`` still has Zenoh's default value (e.g. listen ``tcp/[::]:0``)."""
    return json.loads(conf.get_json(key)) == json.loads(zenoh.Config().get_json(key))


def zenoh_config(
    *,
    listen: Sequence[str] = (LOOPBACK_LISTEN,),
    connect: Sequence[str] = (),
    gossip: bool = True,
    gossip_multihop: bool = False,
    allow_non_loopback: bool = False,
    config_file: str | Path | None = None,
) -> zenoh.Config:
    """A Zenoh peer configuration that is loopback-only unless told otherwise.

    Args:
        listen: endpoints to listen on, e.g. ``["tcp/127.0.0.1:7447"]``.
        connect: endpoints of other peers to connect to.
        gossip: spread locators so peers connect into a full mesh (``scouting/gossip``).
        gossip_multihop: let gossip cross peers that are not directly connected.
        allow_non_loopback: accept endpoints outside 127.0.0.0/8 and ::1.
        config_file: a JSON5 Zenoh configuration to start from. When given, ``listen``,
            ``connect`` and ``gossip`` apply only to keys the file leaves unset, multicast
            scouting is turned off unless the file sets it, and the file's endpoints are
            not checked.

    Raises:
        MeshConfigError: a malformed or (by default) non-loopback endpoint, or a file
            Zenoh refuses.
    """
    if config_file is not None:
        try:
            conf = zenoh.Config.from_file(str(config_file))
        except (zenoh.ZError, OSError, ValueError) as exc:
            raise MeshConfigError("config_file", f"{config_file}: {exc}") from exc
    else:
        conf = zenoh.Config()
    listen_eps = _check_endpoints("listen", list(listen), allow_non_loopback)
    connect_eps = _check_endpoints("connect", list(connect), allow_non_loopback)
    settings = {
        "mode": json.dumps("peer"),
        # Zenoh itself refuses to reassemble anything much larger than a message may be
        "transport/link/rx/max_message_size": json.dumps(ZENOH_MAX_MESSAGE_BYTES),
        # no shared memory: a peer on the same host would otherwise hand over its large
        # payloads as shared-memory segments that this process maps (the flood's +22 MB
        # of RSS), past the reassembly cap above
        "transport/shared_memory/enabled": "false",
        "scouting/multicast/enabled": "false",
        "listen/endpoints": json.dumps(listen_eps),
        "connect/endpoints": json.dumps(connect_eps),
        "scouting/gossip/enabled": json.dumps(gossip),
        "scouting/gossip/multihop": json.dumps(gossip_multihop),
    }
    for key, value in settings.items():
        if config_file is None or _unset(conf, key):
            conf.insert_json5(key, value)
    return conf


class ZenohBus(Bus):
    """A node of the mission mesh over a Zenoh peer session.

    Args:
        config: the node's mesh configuration.
        zconf: the Zenoh configuration; default :func:`zenoh_config` () (loopback only,
            no peers to connect to: others must connect to this node).

    Raises:
        MeshError: the session could not be opened (port in use, bad config).
    """

    def __init__(self, config: MeshConfig, zconf: zenoh.Config | None = None) -> None:
        super().__init__(config)
        self._sub_lock = threading.Lock()
        try:
            self._session = zenoh.open(zconf if zconf is not None else zenoh_config())
        except zenoh.ZError as exc:
            raise MeshError(f"cannot open the Zenoh session: {exc}") from exc
        try:
            self._declare()
        except BaseException:
            self._session.close()
            raise

    def _declare(self) -> None:
        s, keys, me = self._session, self.keys, self.config.node_id
        inbox = self.inbox

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            try:
                size = len(sample.payload)
                if size > inbox.max_bytes:  # not even copied into Python
                    inbox.refuse_oversized(size)
                    return
                inbox.offer(sample.payload.to_bytes(), str(sample.key_expr))
            except Exception as exc:  # never raise into Zenoh's thread (offer does not)
                log.debug("dropping a sample: %s", type(exc).__name__)

        def on_alive(sample: zenoh.Sample) -> None:
            try:
                kind, peer = keys.parse(str(sample.key_expr))
            except ValueError:
                return
            if kind == "alive":
                self._set_alive(peer, sample.kind == zenoh.SampleKind.PUT)

        def on_query(query: zenoh.Query) -> None:
            try:
                query.reply(keys.key("info", me), self._info_reply())
            except Exception:
                log.exception("cannot answer an info query")

        self._on_sample = on_sample
        self._subs: dict[str, zenoh.Subscriber] = {}
        self._subscribe(self.config.vector_from, self.config.filter_kinds)
        self._alive_sub = s.liveliness().declare_subscriber(keys.alive_all, on_alive, history=True)
        self._queryable = None
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._token = None
        if not self.config.observer:
            self._queryable = s.declare_queryable(
                keys.key("info", me), on_query, allowed_origin=zenoh.Locality.REMOTE
            )
            for kind in PUBLISHED_KINDS:
                self._publishers[kind] = s.declare_publisher(
                    keys.key(kind, me),
                    # BLOCK, not DROP: under load DROP loses puts on loopback after ~1 ms
                    # of a full queue, and a lost state is a graph the link model did not
                    # choose (a Zenoh run must match the in-process simulation).
                    congestion_control=zenoh.CongestionControl.BLOCK,
                    express=kind == "state",
                )
            self._token = s.liveliness().declare_token(keys.alive(me))

    def _wanted_keys(self, senders: frozenset[int] | None, kinds: frozenset[str]) -> set[str]:
        """Key expressions to subscribe to: everything, or per sender for ``kinds``."""
        if senders is None:
            return {self.keys.subscription}
        out = {self.keys.key(k, j) for k in sorted(kinds) for j in sorted(senders)}
        out |= {f"{self.keys.prefix}/{k}/*" for k in PUBLISHED_KINDS if k not in kinds}
        return out

    def _subscribe(self, senders: frozenset[int] | None, kinds: frozenset[str]) -> None:
        """Declare the missing subscribers, then drop the unneeded ones.

        The per-sender expressions never overlap, so no sample is delivered twice; a
        sender kept across the change keeps its subscriber and misses nothing.
        """
        want = self._wanted_keys(senders, frozenset(kinds))
        for key in sorted(want - set(self._subs)):
            self._subs[key] = self._session.declare_subscriber(
                key, self._on_sample, allowed_origin=zenoh.Locality.REMOTE
            )
        for key in sorted(set(self._subs) - want):
            self._subs.pop(key).undeclare()

    def listen_to(self, senders: Iterable[int] | None, kinds: Iterable[str] = VECTOR_KINDS) -> None:
        """See :meth:`Bus.listen_to`; here the subscriptions themselves follow."""
        super().listen_to(senders, kinds)
        with self._sub_lock:
            self._check_open()
            self._subscribe(None if senders is None else frozenset(senders), frozenset(kinds))

    @property
    def zid(self) -> str:
        """This session's Zenoh id (hex)."""
        return str(self._session.zid())

    def _transmit(self, kind: str, key: str, payload: bytes) -> None:
        self._publishers[kind].put(payload)

    def _query_info(self, peer: int, timeout: float) -> list[tuple[str, bytes]]:
        replies = self._session.get(
            self.keys.key("info", peer),
            timeout=timeout,
            allowed_destination=zenoh.Locality.REMOTE,
        )
        out = []
        for reply in replies:
            if reply.ok is not None:
                out.append((str(reply.ok.key_expr), reply.ok.payload.to_bytes()))
        return out

    def put_raw(self, key: str, payload: bytes) -> None:
        """Put arbitrary bytes on ``key`` (for fault injection in tests; bypasses signing).

        Blocking congestion control, as for the mesh's own messages: a burst of injected
        messages (one of them over the size cap) must not be dropped by our own queue."""
        self._check_open()
        self._session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)

    def subscribe_sensor(self, key: str, callback: Callable[[bytes], None]) -> None:
        """See :meth:`Bus.subscribe_sensor` (a Zenoh subscriber on this session)."""
        if key.startswith(self.keys.prefix) or any(c in key for c in "*$#?"):
            raise MeshConfigError("key", f"{key!r} is a mesh key or a wildcard")

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.PUT:
                try:
                    callback(sample.payload.to_bytes())
                except Exception:  # never raise into Zenoh's thread
                    log.exception("dropping a sensor sample on %s", sample.key_expr)

        self._sensor_subs = [
            *getattr(self, "_sensor_subs", []),
            self._session.declare_subscriber(key, on_sample),
        ]

    def _shutdown(self) -> None:
        self._session.close()
