"""The wire format: round trip, signing before parsing, the size cap, every rejection."""

from __future__ import annotations

import hashlib
import hmac
import json
import struct

import numpy as np
import pytest

from links.mesh.body import MAX_DEPTH, decode_body, encode_body
from links.mesh.errors import Reason, WireError
from links.mesh.keys import KINDS
from links.mesh.wire import (
    HEADER,
    MAX_MESSAGE_BYTES,
    TAG_BYTES,
    WIRE_VERSION,
    ReplayGuard,
    SeqCounter,
    WireSpec,
    decode,
    frame,
    mission_digest,
    seal,
)

KEY = b"0123456789abcdef-mission-key"
SPEC = WireSpec("exp3", frozenset({1, 2, 3}), dim=3)
SPEC_KEYED = WireSpec("exp3", frozenset({1, 2, 3}), dim=3, key=KEY)


def raw(key: bytes | None = None, body: dict | bytes | None = None, **over: object) -> bytes:
    """A message of sender 2, kind state, round 4, seq 100 with fields changed by ``over``."""
    fields: dict = {"mission": "exp3", "sender": 2, "kind": "state", "round": 4, "seq": 100}
    fields.update(over)
    if body is None:
        body = {"x": [0.1, -2.5, 3.0]}
    data = body if isinstance(body, bytes) else encode_body(body)
    return frame(body=data, key=key, **fields)  # type: ignore[arg-type]


def skeleton(text: bytes, floats: tuple[float, ...] = ()) -> bytes:
    """A body from a hand-written JSON skeleton and float block (what a hostile sender
    could put on the wire)."""
    return struct.pack(">I", len(text)) + text + np.asarray(floats, "<f8").tobytes()


def rejected(payload: bytes, spec: WireSpec = SPEC, key_expr: str | None = None) -> Reason:
    with pytest.raises(WireError) as err:
        decode(payload, spec, key_expr=key_expr)
    return err.value.reason


@pytest.mark.parametrize("key", [None, KEY])
def test_round_trip_keeps_every_field(key: bytes | None) -> None:
    x = [0.1, -1e-300, 1.7976931348623157e308]
    body = {"x": x, "f": 1, "shares": {"1": {"z": [0.5, 0.25], "y": 2.0}}, "best": None}
    env, payload = seal(
        mission="exp3", sender=2, kind="state", round=4, seq=7, body=body, key=key, epoch=3
    )
    spec = SPEC_KEYED if key else SPEC
    got = decode(payload, spec, key_expr="parallax/exp3/state/2")
    assert got == env and got.body == body and got.epoch == 3
    assert got.x == x  # floats survive exactly
    assert (got.tag is not None) == (key is not None)
    assert got.raw == payload


def test_float_arrays_travel_in_binary_and_take_fewer_bytes_than_json() -> None:
    x = [float(v) for v in np.random.default_rng(1).normal(size=40)]
    body = {"x": x, "shares": {str(j): {"z": x, "y": 0.5} for j in range(4)}}
    data = encode_body(body)
    assert decode_body(data) == body
    assert len(data) < 0.6 * len(json.dumps(body, separators=(",", ":")))


def test_header_layout_and_tag_over_header_and_body() -> None:
    env, payload = seal(mission="exp3", sender=1, kind="status", round=5, seq=9, body={}, key=KEY)
    magic, v, code, flags, digest, sender, epoch, rnd, seq, length = HEADER.unpack_from(payload)
    assert (magic, v, code, flags) == (b"PX", WIRE_VERSION, 2, 1)
    assert (digest, sender, epoch, rnd, seq) == (mission_digest("exp3"), 1, 0, 5, 9)
    assert len(payload) == HEADER.size + length + TAG_BYTES
    tag = hmac.new(KEY, payload[:-TAG_BYTES], hashlib.sha256).digest()
    assert payload[-TAG_BYTES:] == tag == env.tag


@pytest.mark.parametrize(
    "payload",
    [
        b"",
        b"\xff\xfe\x00",
        b"not json",
        b'{"v": 2, "mission": "exp3"}',
        b"PX" + b"\x00" * 10,
        b"QX" + raw()[2:],
    ],
    ids=lambda p: repr(p[:20]),
)
def test_garbage_bytes(payload: bytes) -> None:
    assert rejected(payload) is Reason.GARBAGE


def test_anything_over_the_cap_is_dropped_at_the_header_even_if_signed() -> None:
    big = raw(key=KEY, body={"pad": "a" * MAX_MESSAGE_BYTES})
    assert rejected(big, SPEC_KEYED) is Reason.OVERSIZED
    assert rejected(b" " * (MAX_MESSAGE_BYTES + 1)) is Reason.OVERSIZED
    small = WireSpec("exp3", frozenset({1, 2, 3}), dim=3, max_bytes=HEADER.size + 10)
    assert rejected(raw(), small) is Reason.OVERSIZED


@pytest.mark.parametrize("code", [0, 5, 255])
def test_unknown_kinds_are_garbage(code: int) -> None:
    assert rejected(raw(kind=code)) is Reason.GARBAGE


def test_a_length_that_does_not_add_up_is_garbage() -> None:
    good = raw()
    assert rejected(good + b"\x00") is Reason.GARBAGE
    assert rejected(good[:-1]) is Reason.GARBAGE
    unsigned_but_flagged = bytearray(good)
    unsigned_but_flagged[4] = 1  # says a tag follows
    assert rejected(bytes(unsigned_but_flagged)) is Reason.GARBAGE


@pytest.mark.parametrize("version", [0, 1, 2, 4, 255])  # 2: the member list before runs
def test_wrong_version(version: int) -> None:
    assert rejected(raw(version=version)) is Reason.WRONG_VERSION


def test_the_json_envelope_of_version_1_is_not_read() -> None:
    old = b'{"v":1,"mission":"exp3","sender":2,"kind":"state","round":0,"seq":1,"body":{}}'
    assert rejected(old) is Reason.GARBAGE


@pytest.mark.parametrize("mission", ["exp4", "EXP3", "e"])
def test_wrong_mission(mission: str) -> None:
    assert rejected(raw(mission=mission)) is Reason.WRONG_MISSION


@pytest.mark.parametrize("sender", [0, 4, 77])
def test_non_member(sender: int) -> None:
    assert rejected(raw(sender=sender)) is Reason.NON_MEMBER


def test_with_a_key_a_missing_or_wrong_tag_is_forged_before_the_body_is_read() -> None:
    assert rejected(raw(), SPEC_KEYED) is Reason.FORGED
    good = raw(key=KEY)
    assert decode(good, SPEC_KEYED).seq == 100
    for i in (0 + 20, HEADER.size + 3, len(good) - 1):  # header, body, tag
        tampered = bytearray(good)
        tampered[i] ^= 0x01
        assert rejected(bytes(tampered), SPEC_KEYED) in (Reason.FORGED, Reason.NON_MEMBER)
    assert rejected(raw(key=b"another-key-of-16-bytes"), SPEC_KEYED) is Reason.FORGED
    # a body that would be garbage or deep is never looked at without a valid tag
    deep = skeleton(b'{"a":' + b"[" * 5000 + b"]" * 5000 + b"}")
    assert rejected(raw(body=deep), SPEC_KEYED) is Reason.FORGED
    unsigned_tagged = raw(body=deep) + b"\x00" * TAG_BYTES
    assert rejected(unsigned_tagged, SPEC_KEYED) is Reason.GARBAGE  # flag not set


def test_without_a_key_tags_are_not_required() -> None:
    assert decode(raw(), SPEC).tag is None
    assert decode(raw(key=b"whatever-key-16bytes"), SPEC).tag is not None


@pytest.mark.parametrize(
    "text",
    [
        b"[1,2]",
        b"not json",
        b'{"x":{"$f":[0,3]},"x":1}',
        b'{"x":{"$f":[0,4]}}',
        b'{"x":{"$f":[-1,1]}}',
        b'{"x":{"$f":[0,3],"y":1}}',
        b'{"x":{"$f":[0,3]},"$g":1}',
        b'{"x":{"$f":[0,3]},"n":1' + b"0" * 5000 + b"}",
        b'{"x":{"$f":[0,3]},"d":' + b"[" * (MAX_DEPTH + 1) + b"]" * (MAX_DEPTH + 1) + b"}",
        b'{"x":{"$f":[0,3]},"d":' + b"[" * 30_000 + b"]" * 30_000 + b"}",
    ],
    ids=lambda t: t.decode()[:30],
)
def test_a_bad_body_is_garbage_and_never_recurses(text: bytes) -> None:
    body = skeleton(text, (0.0, 1.0, 2.0))
    assert rejected(raw(key=KEY, body=body), SPEC_KEYED) is Reason.GARBAGE


def test_a_block_that_is_not_whole_doubles_is_garbage() -> None:
    body = skeleton(b'{"x":{"$f":[0,3]}}', (0.0, 1.0, 2.0)) + b"\x00"
    assert rejected(raw(body=body)) is Reason.GARBAGE


@pytest.mark.parametrize(
    ("text", "floats"),
    [
        (b'{"x":{"$f":[0,3]}}', (float("nan"), 0.0, 0.0)),
        (b'{"x":{"$f":[0,3]}}', (0.0, float("inf"), 0.0)),
        (b'{"x":[NaN,0,0]}', ()),
        (b'{"x":[1e999,0,0]}', ()),
        (b'{"x":[0,0,0],"deep":{"a":[[-Infinity]]}}', ()),
        (b'{"x":[0,0,0],"t":1e400}', ()),
        (b'{"x":[1' + b"0" * 400 + b",0,0]}", ()),
    ],
    ids=lambda t: repr(t)[:30],
)
def test_non_finite_numbers_anywhere_are_bad_values(text: bytes, floats: tuple) -> None:
    assert rejected(raw(body=skeleton(text, floats))) is Reason.BAD_VALUE


@pytest.mark.parametrize(
    "body",
    [{}, {"x": [1.0, 2.0]}, {"x": [1.0, 2.0, 3.0, 4.0]}, {"x": "1,2,3"}, {"x": [1.0, "2", 3.0]}],
    ids=str,
)
def test_vector_of_wrong_shape_is_bad_value(body: dict[str, object]) -> None:
    assert rejected(raw(body=body)) is Reason.BAD_VALUE


def test_commit_is_not_a_kind() -> None:
    """The committed plan is never published on its own key: ``commit`` is garbage."""
    assert "commit" not in KINDS
    with pytest.raises(WireError):
        seal(mission="exp3", sender=1, kind="commit", round=0, seq=0, body={"x": [1.0]})


def test_status_beat_and_info_need_no_vector() -> None:
    assert decode(raw(kind="status", body={"phase": "hold"}), SPEC).body == {"phase": "hold"}
    assert decode(raw(kind="info", body={}), SPEC).kind == "info"
    assert decode(raw(kind="beat", body={"members": [1, 2]}), SPEC).kind == "beat"


def test_key_expression_must_agree_with_the_header() -> None:
    assert decode(raw(), SPEC, key_expr="parallax/exp3/state/2").sender == 2
    assert rejected(raw(), key_expr="parallax/exp3/state/3") is Reason.GARBAGE
    assert rejected(raw(), key_expr="parallax/exp3/status/2") is Reason.GARBAGE
    assert rejected(raw(), key_expr="parallax/exp3/whatever") is Reason.GARBAGE


def test_seal_refuses_what_it_could_not_send() -> None:
    with pytest.raises(WireError) as err:
        seal(mission="exp3", sender=1, kind="state", round=0, seq=0, body={"x": [float("nan")]})
    assert err.value.reason is Reason.BAD_VALUE
    with pytest.raises(WireError):
        seal(mission="exp3", sender=1, kind="status", round=0, seq=0, body={"o": object()})
    with pytest.raises(WireError) as err:
        seal(mission="exp3", sender=1, kind="status", round=0, seq=0, body={"$f": 1})
    assert err.value.reason is Reason.GARBAGE
    with pytest.raises(WireError):
        seal(mission="exp3", sender=1, kind="status", round=-1, seq=0, body={})


def test_replay_guard_needs_strictly_increasing_seq_per_sender_and_kind() -> None:
    guard = ReplayGuard()

    def env(sender: int, kind: str, seq: int):
        return decode(raw(sender=sender, kind=kind, seq=seq, body={"x": [0.0, 0.0, 0.0]}), SPEC)

    assert guard.accept(env(1, "state", 10))
    assert not guard.accept(env(1, "state", 10))
    assert not guard.accept(env(1, "state", 9))
    assert guard.accept(env(1, "state", 11))
    assert guard.accept(env(2, "state", 5))  # other sender
    assert guard.accept(env(1, "status", 3))  # other kind


def test_seq_counter_is_strictly_increasing_even_if_the_clock_steps_back() -> None:
    times = iter([5_000_000, 5_000_000, 4_000_000, 9_000_000, 9_000_000])
    c = SeqCounter(lambda: next(times))
    got = [c.next() for _ in range(5)]
    assert got == [5000, 5001, 5002, 9000, 9001]


def test_seq_counter_is_seeded_from_the_wall_clock() -> None:
    import time

    before = time.time_ns() // 1000
    s = SeqCounter().next()
    assert before <= s <= time.time_ns() // 1000


@pytest.mark.parametrize("body", [{}, {"x": "123"}, {"x": 5}, {"x": [1, "a"]}, {"x": {"a": 1}}])
def test_seal_needs_a_vector_for_state(body: dict[str, object]) -> None:
    with pytest.raises(WireError) as err:
        seal(mission="exp3", sender=1, kind="state", round=0, seq=0, body=body)
    assert err.value.reason is Reason.BAD_VALUE
    assert seal(mission="exp3", sender=1, kind="state", round=0, seq=0, body={"x": (1, 2)})[
        0
    ].x == [1.0, 2.0]


def test_with_a_roster_only_the_senders_own_signature_is_accepted() -> None:
    from links.mesh.identity import make_identities, private_key, roster_keys

    seeds, public = make_identities([1, 2, 3])
    spec = WireSpec("exp3", frozenset({1, 2, 3}), dim=3, key=KEY, roster=roster_keys(public))
    body = {"x": [0.1, -2.5, 3.0]}

    def sealed(sender: int, signer: int | None, key: bytes = KEY) -> bytes:
        identity = None if signer is None else private_key(seeds[signer])
        return seal(
            mission="exp3",
            sender=sender,
            kind="state",
            round=4,
            seq=9,
            body=body,
            key=key,
            identity=identity,
        )[1]

    assert decode(sealed(2, 2), spec).body == body
    # member 3 holds the mission key: its tag is good, but it cannot sign as member 2
    assert rejected(sealed(2, 3), spec) is Reason.IMPERSONATED
    assert rejected(sealed(2, None), spec) is Reason.IMPERSONATED
    # an outsider's signature under a wrong mission key is stopped by the tag first
    assert rejected(sealed(2, 2, key=b"another-key-of-16-bytes"), spec) is Reason.FORGED
    tampered = bytearray(sealed(2, 2))
    tampered[HEADER.size + 2] ^= 1  # a body byte: the tag (checked first) breaks
    assert rejected(bytes(tampered), spec) is Reason.FORGED
    # without a roster a signed message still reads (the signature is just carried)
    assert decode(sealed(2, 3), SPEC_KEYED).body == body


def _random_body(rng: np.random.Generator, depth: int = 0) -> dict:
    """A JSON-like tree of every kind of value a sender may put in a body."""

    def value(d: int) -> object:
        pick = int(rng.integers(0, 13 if d < 4 else 9))
        scalars = [
            None,
            bool(rng.integers(2)),
            int(rng.integers(-(10**12), 10**12)),
            float(rng.normal() * 10.0 ** rng.integers(-300, 300)),
            "uav ✈ \u00e9",
            np.float64(rng.normal()),
            np.int64(rng.integers(-5, 5)),
            -0.0,
            "",
        ]
        if pick < len(scalars):
            return scalars[pick]
        n = int(rng.integers(0, 5))
        if pick == 9:
            return [float(v) for v in rng.normal(size=n + 1)]  # a float array
        if pick == 10:
            return np.asarray(rng.normal(size=n + 1), dtype=np.float32)
        if pick == 11:
            return tuple(value(d + 1) for _ in range(n))
        return {f"k{i}": value(d + 1) for i in range(n)}

    return {"x": [float(v) for v in rng.normal(size=3)], **{f"f{i}": value(1) for i in range(6)}}


@pytest.mark.parametrize("seed", range(40))
def test_the_sender_s_envelope_is_what_every_receiver_decodes(seed: int) -> None:
    """``seal`` builds its envelope's body in the encoding pass, not by decoding its own
    bytes: it must be exactly (types included) what ``decode`` gives a receiver."""
    body = _random_body(np.random.default_rng(seed))
    env, payload = seal(mission="exp3", sender=2, kind="state", round=4, seq=9, body=body, key=KEY)
    got = decode(payload, SPEC_KEYED)
    assert json.dumps(env.body, sort_keys=True) == json.dumps(got.body, sort_keys=True)
    assert env.body == got.body == decode_body(encode_body(body))

    def types(v: object) -> object:
        if isinstance(v, dict):
            return {k: types(e) for k, e in v.items()}
        if isinstance(v, list):
            return [types(e) for e in v]
        return type(v).__name__

    assert types(env.body) == types(got.body)


def test_a_body_the_receivers_would_refuse_is_refused_at_the_sender() -> None:
    nested: object = []
    for _ in range(MAX_DEPTH):
        nested = [nested]
    for body in ({"x": [1.0], "d": nested}, {"x": [1.0], "many": list(range(100_001))}):
        with pytest.raises(WireError) as err:
            seal(mission="exp3", sender=2, kind="state", round=4, seq=9, body=body)
        assert err.value.reason is Reason.GARBAGE
