"""The wire format: a versioned JSON envelope, signed with an optional mission key.

Every message is one compact JSON object (UTF-8, at most :data:`MAX_MESSAGE_BYTES`)::

    {"body":{"x":[0.5,1.25]},"kind":"state","mission":"exp3","round":7,
     "sender":4,"seq":1765732800000123,"tag":"9f...","v":1}

=========  =====================================================================
``v``      int, the wire version, :data:`WIRE_VERSION` (1)
``mission`` str, the mission id (also the second chunk of the key expression)
``sender`` int, the node id; must be a member of the formation
``kind``   ``"state"``, ``"status"`` or ``"info"``
``round``  int ≥ 0, the sender's DSSPA round
``seq``    int ≥ 0, strictly increasing per sender; seeded from the wall clock in
           microseconds so that a restarted node's numbers are still higher
``body``   object; for ``state`` it holds ``"x"``: a list of ``dim``
           finite numbers (the decision vector)
``tag``    optional: lowercase hex HMAC-SHA256, keyed with the mission key, over the
           canonical encoding of all the other fields
=========  =====================================================================

The canonical encoding is ``json.dumps(fields, sort_keys=True, separators=(",", ":"),
ensure_ascii=True, allow_nan=False)`` encoded as ASCII; the sender sends exactly that
(plus the tag), and the receiver re-encodes what it parsed the same way to check the tag.

JSON from the standard library is enough here: messages are small (a decision vector of
a few hundred numbers at most), Python's float ``repr`` round-trips exactly, and it needs
no extra dependency on a flight computer.

:func:`decode` checks, in this order, and raises :class:`~links.mesh.errors.WireError`
with the first failing reason: size, UTF-8 and JSON syntax, duplicate keys → ``garbage``;
the ``NaN``/``Infinity`` literals → ``bad_value``; not an object → ``garbage``; ``v``
missing → ``garbage``, not 1 → ``wrong_version``; unknown or missing keys, wrong types, a
key expression that disagrees with ``kind``/``sender`` → ``garbage``; ``mission`` →
``wrong_mission``; ``sender`` not a member → ``non_member``; negative ``round``/``seq``,
a non-finite number anywhere (``1e999`` parses to infinity), ``body.x`` of the wrong
length or type → ``bad_value``; with a mission key, a missing or wrong tag → ``forged``.
Replays need state and are checked by :class:`ReplayGuard`.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from links.mesh.errors import Reason, WireError
from links.mesh.keys import KINDS, MissionKeys, validate_mission

WIRE_VERSION = 1
MAX_MESSAGE_BYTES = 1 << 20
VECTOR_KINDS: frozenset[str] = frozenset({"state"})
"""Kinds whose body must carry the decision vector ``x``."""

_REQUIRED = frozenset({"v", "mission", "sender", "kind", "round", "seq", "body"})
_ALLOWED = _REQUIRED | {"tag"}
_TAG_LEN = 64  # hex digits of a SHA-256 digest


@dataclass(frozen=True, slots=True)
class Envelope:
    """One validated message. ``body`` is a plain dict: treat it as read-only.

    For kind ``state``, ``body["x"]`` is a list of ``float`` of the
    configured dimension (ints on the wire are converted).
    """

    mission: str
    sender: int
    kind: str
    round: int
    seq: int
    body: dict[str, Any]
    v: int = WIRE_VERSION
    tag: str | None = None

    @property
    def x(self) -> list[float]:
        """The decision vector of a ``state`` message."""
        return self.body["x"]

    def fields(self) -> dict[str, Any]:
        """The signed fields (everything but ``tag``) as a dict."""
        return {
            "v": self.v,
            "mission": self.mission,
            "sender": self.sender,
            "kind": self.kind,
            "round": self.round,
            "seq": self.seq,
            "body": self.body,
        }


@dataclass(frozen=True, slots=True)
class WireSpec:
    """What a receiver expects of every message.

    Attributes:
        mission: the mission id.
        members: node ids allowed to send.
        dim: length of ``body.x`` for ``state``; ``None`` accepts any length ≥ 1.
        key: the pre-shared mission key; when set, every message must carry a valid tag
            and replays are rejected.
    """

    mission: str
    members: frozenset[int]
    dim: int | None = None
    key: bytes | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        validate_mission(self.mission)
        object.__setattr__(self, "members", frozenset(self.members))


def canonical(fields: Mapping[str, Any]) -> bytes:
    """The canonical encoding of ``fields`` (sorted keys, compact, ASCII, no NaN)."""
    return json.dumps(
        fields, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False
    ).encode("ascii")


def compute_tag(key: bytes, fields: Mapping[str, Any]) -> str:
    """HMAC-SHA256 of :func:`canonical` ``(fields)`` under ``key``, as lowercase hex."""
    return hmac.new(key, canonical(fields), hashlib.sha256).hexdigest()


def seal(
    *,
    mission: str,
    sender: int,
    kind: str,
    round: int,
    seq: int,
    body: Mapping[str, Any],
    key: bytes | None = None,
) -> tuple[Envelope, bytes]:
    """Build an envelope and its wire bytes; sign it if ``key`` is given.

    Raises:
        WireError: ``bad_value`` if the body holds a non-finite number or something JSON
            cannot encode, ``garbage`` for an unknown kind.
    """
    if kind not in KINDS:
        raise WireError(Reason.GARBAGE, f"unknown kind {kind!r}")
    body_dict = dict(body)
    if kind in VECTOR_KINDS:
        x = body_dict.get("x")
        if isinstance(x, str | bytes | dict) or not hasattr(x, "__iter__"):
            raise WireError(Reason.BAD_VALUE, f"{kind} body needs x, a sequence of numbers")
        try:
            body_dict["x"] = [float(v) for v in x]  # type: ignore[union-attr]
        except (TypeError, ValueError, OverflowError) as exc:
            raise WireError(Reason.BAD_VALUE, f"x: {exc}") from None
    env = Envelope(mission, sender, kind, round, seq, body_dict)
    fields_ = env.fields()
    try:
        text = canonical(fields_)
    except (ValueError, TypeError) as exc:
        raise WireError(Reason.BAD_VALUE, f"body cannot be encoded: {exc}") from exc
    if key is None:
        return env, text
    tag = hmac.new(key, text, hashlib.sha256).hexdigest()
    env = Envelope(mission, sender, kind, round, seq, body_dict, tag=tag)
    return env, canonical({**fields_, "tag": tag})


class _NonFiniteError(Exception):
    pass


def _reject_constant(name: str) -> Any:
    raise _NonFiniteError(name)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(pairs)
    if len(out) != len(pairs):
        raise WireError(Reason.GARBAGE, "duplicate key in a JSON object")
    return out


def _all_finite(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_all_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(_all_finite(v) for v in value)
    return True


def _is_int(value: Any) -> bool:
    return type(value) is int


def decode(payload: bytes, spec: WireSpec, *, key_expr: str | None = None) -> Envelope:
    """Parse and validate one message; see the module docstring for the checks.

    Args:
        payload: the bytes received.
        spec: what is expected (mission, members, dimension, key).
        key_expr: the key expression the message arrived on, if any; it must agree
            with the envelope's ``kind`` and ``sender``.

    Raises:
        WireError: with the reason of the first failed check.
    """
    doc = _parse(payload)
    _check_shape(doc)
    _check_origin(doc, spec, key_expr)
    sent_x = _check_values(doc, spec)
    if spec.key is not None:
        _check_tag(doc, spec.key, sent_x)
    return Envelope(
        doc["mission"],
        doc["sender"],
        doc["kind"],
        doc["round"],
        doc["seq"],
        doc["body"],
        v=WIRE_VERSION,
        tag=doc.get("tag"),
    )


def _parse(payload: bytes) -> dict[str, Any]:
    """Size, UTF-8, JSON syntax, duplicate keys, non-finite literals, an object."""
    if len(payload) > MAX_MESSAGE_BYTES:
        raise WireError(Reason.GARBAGE, f"{len(payload)} bytes > {MAX_MESSAGE_BYTES}")
    try:
        doc = json.loads(
            payload.decode("utf-8"),
            parse_constant=_reject_constant,
            object_pairs_hook=_no_duplicates,
        )
    except _NonFiniteError as exc:
        raise WireError(Reason.BAD_VALUE, f"non-finite literal {exc}") from None
    except (ValueError, RecursionError) as exc:  # bad UTF-8, bad JSON, too many digits
        raise WireError(Reason.GARBAGE, f"not JSON: {type(exc).__name__}") from None
    if not isinstance(doc, dict):
        raise WireError(Reason.GARBAGE, f"not a JSON object but {type(doc).__name__}")
    return doc


def _check_shape(doc: dict[str, Any]) -> None:
    """The version, then the fields present and of their types."""
    if "v" not in doc:
        raise WireError(Reason.GARBAGE, "no version field 'v'")
    if not _is_int(doc["v"]) or doc["v"] != WIRE_VERSION:
        raise WireError(Reason.WRONG_VERSION, f"v={doc['v']!r}, expected {WIRE_VERSION}")
    keys = doc.keys()
    if missing := _REQUIRED - keys:
        raise WireError(Reason.GARBAGE, f"missing fields {sorted(missing)}")
    if unknown := keys - _ALLOWED:
        raise WireError(Reason.GARBAGE, f"unknown fields {sorted(unknown)}")
    tag = doc.get("tag")
    if not isinstance(doc["mission"], str):
        raise WireError(Reason.GARBAGE, "mission is not a string")
    if not all(_is_int(doc[k]) for k in ("sender", "round", "seq")):
        raise WireError(Reason.GARBAGE, "sender, round and seq must be integers")
    if doc["kind"] not in KINDS:
        raise WireError(Reason.GARBAGE, f"unknown kind {doc['kind']!r}")
    if not isinstance(doc["body"], dict):
        raise WireError(Reason.GARBAGE, "body is not an object")
    if tag is not None and not (isinstance(tag, str) and len(tag) == _TAG_LEN):
        raise WireError(Reason.GARBAGE, "tag is not 64 hex digits")


def _check_origin(doc: dict[str, Any], spec: WireSpec, key_expr: str | None) -> None:
    """The mission, a member as sender, and a key expression that agrees."""
    mission, sender, kind = doc["mission"], doc["sender"], doc["kind"]
    if mission != spec.mission:
        raise WireError(Reason.WRONG_MISSION, f"mission {mission!r}, expected {spec.mission!r}")
    if sender not in spec.members:
        raise WireError(Reason.NON_MEMBER, f"sender {sender} is not a member")
    if key_expr is None:
        return
    try:
        key_kind, key_sender = MissionKeys(spec.mission).parse(key_expr)
    except ValueError as exc:
        raise WireError(Reason.GARBAGE, str(exc)) from None
    if (key_kind, key_sender) != (kind, sender):
        raise WireError(
            Reason.GARBAGE, f"key says {key_kind}/{key_sender}, envelope says {kind}/{sender}"
        )


def _check_values(doc: dict[str, Any], spec: WireSpec) -> list[Any] | None:
    """Non-negative round and seq, finite numbers, ``body.x`` of ``spec.dim`` numbers.

    Converts ``body["x"]`` to floats in place; returns ``x`` as it was sent (None for
    kinds without a vector), which is what the tag covers.
    """
    body = doc["body"]
    if doc["round"] < 0 or doc["seq"] < 0:
        raise WireError(Reason.BAD_VALUE, f"negative round {doc['round']} or seq {doc['seq']}")
    if not _all_finite(body):
        raise WireError(Reason.BAD_VALUE, "non-finite number in body")
    if doc["kind"] not in VECTOR_KINDS:
        return None
    x = body.get("x")
    if not isinstance(x, list) or not all(isinstance(v, float) or _is_int(v) for v in x):
        raise WireError(Reason.BAD_VALUE, "body.x is not a list of numbers")
    if (spec.dim is None and not x) or (spec.dim is not None and len(x) != spec.dim):
        raise WireError(Reason.BAD_VALUE, f"body.x has {len(x)} values, expected {spec.dim}")
    try:
        body["x"] = [float(v) for v in x]
    except OverflowError:  # an int beyond the float range
        raise WireError(Reason.BAD_VALUE, "number out of float range in body.x") from None
    return x


def _check_tag(doc: dict[str, Any], key: bytes, sent_x: list[Any] | None) -> None:
    """The HMAC tag over what the sender signed: its numbers, not our floats."""
    tag = doc.get("tag")
    if tag is None:
        raise WireError(Reason.FORGED, "no tag but a mission key is configured")
    fields_ = {k: v for k, v in doc.items() if k != "tag"}
    if sent_x is not None:
        fields_["body"] = {**doc["body"], "x": sent_x}
    if not hmac.compare_digest(compute_tag(key, fields_), tag):
        raise WireError(Reason.FORGED, "tag does not match")


class ReplayGuard:
    """Remembers the last accepted ``seq`` per ``(sender, kind)``; thread-safe.

    Kinds are tracked separately because a query reply (``info``) may overtake a put on
    the way; within one kind Zenoh delivers a sender's messages in order.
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
