"""The wire format: a fixed binary header, the body, and a tag checked before the body.

Every message is ``header | body | tag``:

=============  =====  ==============================================================
field          bytes  meaning
=============  =====  ==============================================================
magic          2      ``b"PX"``
version        1      :data:`WIRE_VERSION` (3)
kind           1      1 ``state``, 2 ``status``, 3 ``info``, 4 ``beat``
flags          1      bit 0: a tag follows; bit 1: a signature follows the body
(reserved)     1      0
mission        8      the first 8 bytes of SHA-256 of the mission id
sender         4      the node id (unsigned, big-endian like every field)
epoch          4      the sender's epoch number (0 where it has none)
round          4      the sender's round (or its status number)
seq            8      strictly increasing per sender; seeded from the wall clock in µs
length         4      bytes of the body
body           length :mod:`links.mesh.body`: a JSON skeleton and a float64 block
signature      64     optional: Ed25519 by the sender's own key over header and body
tag            32     HMAC-SHA256 under the mission key of everything before it
=============  =====  ==============================================================

:func:`decode` checks, in this order, and raises :class:`~links.mesh.errors.WireError`
with the first failing reason, touching the body only once the header and the tag
passed: more bytes than the cap → ``oversized``; shorter than a header, wrong magic →
``garbage``; another version → ``wrong_version``; unknown kind → ``garbage``; mission →
``wrong_mission``; sender not a member → ``non_member``; a key expression that disagrees
with kind or sender, a length that does not add up → ``garbage``; with a mission key, no
tag or a wrong one → ``forged``; with a roster of the members' public keys, no signature
or one that is not the sender's → ``impersonated`` (someone holding the mission key
signing as another member). Only then is the body decoded (``garbage``,
``bad_value``: see :mod:`links.mesh.body`) and, for ``state``, ``x`` checked
(``bad_value``). Replays need state and are checked by :class:`ReplayGuard`. Without a
key a tag, if present, is not checked (there is nothing to check it with).
"""

from __future__ import annotations

import functools
import hashlib
import hmac
import struct
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from links.mesh.body import decode_body, encode_and_decode
from links.mesh.errors import Reason, WireError
from links.mesh.keys import MissionKeys, validate_mission

WIRE_VERSION = 3
"""3 since the `state` body names its epoch's members as runs of ids (2: as a list)."""
MAGIC = b"PX"
MAX_MESSAGE_BYTES = 64 * 1024
"""Default cap of a message: the state message of the 19-UAV scenarios is a few kB."""
VECTOR_KINDS: frozenset[str] = frozenset({"state"})
"""Kinds whose body must carry the decision vector ``x``."""
KIND_CODES: dict[str, int] = {"state": 1, "status": 2, "info": 3, "beat": 4}
_KIND_NAMES = {v: k for k, v in KIND_CODES.items()}
FLAG_TAGGED = 1
FLAG_SIGNED = 2
SIGNATURE_BYTES = 64
HEADER = struct.Struct(">2sBBBx8sIIIQI")
TAG_BYTES = 32
_U32 = (1 << 32) - 1
_U64 = (1 << 64) - 1


@functools.lru_cache(maxsize=64)
def mission_digest(mission: str) -> bytes:
    """The 8 header bytes that name a mission."""
    return hashlib.sha256(mission.encode("ascii")).digest()[:8]


@dataclass(frozen=True, slots=True)
class Envelope:
    """One validated message. ``body`` is a plain dict: treat it as read-only.

    For kind ``state``, ``body["x"]`` is a list of ``float`` of the configured
    dimension. ``raw`` is the message as received (or sent).
    """

    mission: str
    sender: int
    kind: str
    round: int
    seq: int
    body: dict[str, Any]
    v: int = WIRE_VERSION
    tag: bytes | None = None
    epoch: int = 0
    raw: bytes = field(default=b"", repr=False, compare=False)

    @property
    def x(self) -> list[float]:
        """The decision vector of a ``state`` message."""
        return self.body["x"]


@dataclass(frozen=True, slots=True)
class WireSpec:
    """What a receiver expects of every message.

    Attributes:
        mission: the mission id.
        members: node ids allowed to send.
        dim: length of ``body.x`` for ``state``; ``None`` accepts any length ≥ 1.
        key: the pre-shared mission key; when set, every message must carry a valid tag
            and replays are rejected.
        max_bytes: messages longer than this are dropped at the header.
        roster: each member's Ed25519 public key (``cryptography`` objects); when set,
            every message must be signed by its sender's own key.
    """

    mission: str
    members: frozenset[int]
    dim: int | None = None
    key: bytes | None = field(default=None, repr=False)
    max_bytes: int = MAX_MESSAGE_BYTES
    roster: Mapping[int, Any] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        validate_mission(self.mission)
        object.__setattr__(self, "members", frozenset(self.members))


def frame(
    *,
    mission: str,
    sender: int,
    kind: str | int,
    round: int,
    seq: int,
    body: bytes,
    key: bytes | None = None,
    epoch: int = 0,
    version: int = WIRE_VERSION,
    identity: Any = None,
) -> bytes:
    """Header, body bytes, (with ``identity``, an Ed25519 private key) signature and
    (with ``key``) tag: the raw message. Tests use it to build messages no honest sender
    would (another version, any kind code)."""
    code = KIND_CODES[kind] if isinstance(kind, str) else kind
    flags = (FLAG_TAGGED if key is not None else 0) | (FLAG_SIGNED if identity else 0)
    head = HEADER.pack(
        MAGIC, version, code, flags, mission_digest(mission), sender, epoch, round, seq, len(body)
    )
    out = head + body
    if identity is not None:
        out += identity.sign(out)
    if key is None:
        return out
    return out + hmac.new(key, out, hashlib.sha256).digest()


def seal(
    *,
    mission: str,
    sender: int,
    kind: str,
    round: int,
    seq: int,
    body: Mapping[str, Any],
    key: bytes | None = None,
    epoch: int = 0,
    identity: Any = None,
) -> tuple[Envelope, bytes]:
    """Build an envelope and its wire bytes; tag it if ``key`` is given, sign it if
    ``identity`` (the sender's Ed25519 private key) is.

    Raises:
        WireError: ``bad_value`` if the body holds a non-finite number or something JSON
            cannot encode, or a header field is out of range; ``garbage`` for an unknown
            kind or a reserved body key.
    """
    if kind not in KIND_CODES:
        raise WireError(Reason.GARBAGE, f"unknown kind {kind!r}")
    in_range = 0 <= sender <= _U32 and 0 <= epoch <= _U32 and 0 <= round <= _U32
    if not (in_range and 0 <= seq <= _U64):
        raise WireError(Reason.BAD_VALUE, "sender, epoch, round or seq out of range")
    body_dict = dict(body)
    if kind in VECTOR_KINDS:
        x = body_dict.get("x")
        if isinstance(x, str | bytes | dict) or not hasattr(x, "__iter__"):
            raise WireError(Reason.BAD_VALUE, f"{kind} body needs x, a sequence of numbers")
        try:
            body_dict["x"] = [float(v) for v in x]  # type: ignore[union-attr]
        except (TypeError, ValueError, OverflowError) as exc:
            raise WireError(Reason.BAD_VALUE, f"x: {exc}") from None
        if not body_dict["x"]:
            raise WireError(Reason.BAD_VALUE, "x is empty")
    encoded, decoded = encode_and_decode(body_dict)  # decoded: what receivers get
    payload = frame(
        mission=mission,
        sender=sender,
        kind=kind,
        round=round,
        seq=seq,
        body=encoded,
        key=key,
        epoch=epoch,
        identity=identity,
    )
    tag = payload[-TAG_BYTES:] if key is not None else None
    env = Envelope(mission, sender, kind, round, seq, decoded, tag=tag, epoch=epoch, raw=payload)
    return env, payload


def decode(payload: bytes, spec: WireSpec, *, key_expr: str | None = None) -> Envelope:
    """Check and decode one message; see the module docstring for the checks.

    Args:
        payload: the bytes received.
        spec: what is expected (mission, members, dimension, key, size cap).
        key_expr: the key expression the message arrived on, if any; it must agree
            with the header's kind and sender.

    Raises:
        WireError: with the reason of the first failed check.
    """
    kind, sender, epoch, round_, seq, body_end, flags = _check_header(payload, spec, key_expr)
    view = memoryview(payload)
    signed_end = body_end + (SIGNATURE_BYTES if flags & FLAG_SIGNED else 0)
    tag = bytes(view[signed_end:]) if flags & FLAG_TAGGED else None
    if spec.key is not None:
        if tag is None:
            raise WireError(Reason.FORGED, "no tag but a mission key is configured")
        want = hmac.new(spec.key, view[:signed_end], hashlib.sha256).digest()
        if not hmac.compare_digest(want, tag):
            raise WireError(Reason.FORGED, "tag does not match")
    if spec.roster is not None:
        _check_signature(view, body_end, signed_end, spec.roster.get(sender), sender)
    body = decode_body(memoryview(payload)[HEADER.size : body_end])
    if kind in VECTOR_KINDS:
        _check_vector(body, spec.dim)
    return Envelope(
        spec.mission, sender, kind, round_, seq, body, tag=tag, epoch=epoch, raw=bytes(payload)
    )


def _check_signature(
    view: memoryview, body_end: int, signed_end: int, public: Any, sender: int
) -> None:
    """The sender's own Ed25519 signature over header and body."""
    from cryptography.exceptions import InvalidSignature

    if signed_end == body_end or public is None:
        raise WireError(Reason.IMPERSONATED, f"not signed by member {sender}'s key")
    try:
        public.verify(bytes(view[body_end:signed_end]), bytes(view[:body_end]))
    except InvalidSignature:
        raise WireError(Reason.IMPERSONATED, f"signature is not member {sender}'s") from None


def _check_header(
    payload: bytes, spec: WireSpec, key_expr: str | None
) -> tuple[str, int, int, int, int, int, int]:
    """Size, magic, version, kind, mission, sender, key expression, length."""
    n = len(payload)
    if n > spec.max_bytes:
        raise WireError(Reason.OVERSIZED, f"{n} bytes > {spec.max_bytes}")
    if n < HEADER.size:
        raise WireError(Reason.GARBAGE, f"{n} bytes, shorter than a header")
    magic, version, code, flags, digest, sender, epoch, round_, seq, length = HEADER.unpack_from(
        payload
    )
    if magic != MAGIC:
        raise WireError(Reason.GARBAGE, "not a parallax message (magic)")
    if version != WIRE_VERSION:
        raise WireError(Reason.WRONG_VERSION, f"version {version}, expected {WIRE_VERSION}")
    kind = _KIND_NAMES.get(code)
    if kind is None or flags & ~(FLAG_TAGGED | FLAG_SIGNED):
        raise WireError(Reason.GARBAGE, f"unknown kind {code} or flags {flags}")
    if digest != mission_digest(spec.mission):
        raise WireError(Reason.WRONG_MISSION, f"not mission {spec.mission!r}")
    if sender not in spec.members:
        raise WireError(Reason.NON_MEMBER, f"sender {sender} is not a member")
    if key_expr is not None:
        try:
            key_kind, key_sender = MissionKeys(spec.mission).parse(key_expr)
        except ValueError as exc:
            raise WireError(Reason.GARBAGE, str(exc)) from None
        if (key_kind, key_sender) != (kind, sender):
            raise WireError(
                Reason.GARBAGE, f"key says {key_kind}/{key_sender}, header says {kind}/{sender}"
            )
    body_end = HEADER.size + length
    trailer = (TAG_BYTES if flags & FLAG_TAGGED else 0) + (
        SIGNATURE_BYTES if flags & FLAG_SIGNED else 0
    )
    if body_end + trailer != n:
        raise WireError(Reason.GARBAGE, f"length {length} does not add up to {n} bytes")
    return kind, sender, epoch, round_, seq, body_end, flags


def _check_vector(body: dict[str, Any], dim: int | None) -> None:
    """``body.x``: a list of ``dim`` finite numbers (ints converted to floats)."""
    x = body.get("x")
    if not isinstance(x, list) or not all(isinstance(v, float) or type(v) is int for v in x):
        raise WireError(Reason.BAD_VALUE, "body.x is not a list of numbers")
    if (dim is None and not x) or (dim is not None and len(x) != dim):
        raise WireError(Reason.BAD_VALUE, f"body.x has {len(x)} values, expected {dim}")
    try:
        body["x"] = [float(v) for v in x]
    except OverflowError:
        raise WireError(Reason.BAD_VALUE, "number out of float range in body.x") from None


class ReplayGuard:
    """Remembers the last accepted ``seq`` per ``(sender, kind)``; thread-safe.

    Kinds are tracked separately because a query reply (``info``) may overtake a put on
    the way; within one kind Zenoh delivers a sender's messages in order. Senders are
    members (checked before), so the table stays small.
    """

    def __init__(self) -> None:
        self._last: dict[tuple[int, str], int] = {}
        self._lock = threading.Lock()

    def accept(self, env: Envelope) -> bool:
        """Record ``env.seq`` and return True if it is above the last accepted one."""
        with self._lock:
            slot = (env.sender, env.kind)
            last = self._last.get(slot)
            if last is not None and env.seq <= last:
                return False
            self._last[slot] = env.seq
            return True


class SeqCounter:
    """Strictly increasing sequence numbers, never below the wall clock in µs.

    ``next() = max(previous + 1, clock_us())``: a restarted node starts above everything
    it sent before, provided the clock did not step back.
    """

    def __init__(self, clock_ns: Callable[[], int] = time.time_ns) -> None:
        self._clock_ns = clock_ns
        self._last = -1
        self._lock = threading.Lock()

    def next(self) -> int:
        with self._lock:
            self._last = max(self._last + 1, self._clock_ns() // 1000)
            return self._last
