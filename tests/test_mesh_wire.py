"""The wire format: round trip, signing, and every rejection reason."""

from __future__ import annotations

import hashlib
import hmac
import json

import pytest

from links.mesh.errors import Reason, WireError
from links.mesh.keys import KINDS
from links.mesh.wire import (
    MAX_MESSAGE_BYTES,
    ReplayGuard,
    SeqCounter,
    WireSpec,
    canonical,
    decode,
    seal,
)

KEY = b"0123456789abcdef-mission-key"
SPEC = WireSpec("exp3", frozenset({1, 2, 3}), dim=3)
SPEC_KEYED = WireSpec("exp3", frozenset({1, 2, 3}), dim=3, key=KEY)


def fields(**over: object) -> dict[str, object]:
    base: dict[str, object] = {
        "v": 1,
        "mission": "exp3",
        "sender": 2,
        "kind": "state",
        "round": 4,
        "seq": 100,
        "body": {"x": [0.1, -2.5, 3.0]},
    }
    base.update(over)
    return base


def raw(**over: object) -> bytes:
    return json.dumps(fields(**over)).encode()


def rejected(payload: bytes, spec: WireSpec = SPEC, key_expr: str | None = None) -> Reason:
    with pytest.raises(WireError) as err:
        decode(payload, spec, key_expr=key_expr)
    return err.value.reason


@pytest.mark.parametrize("key", [None, KEY])
def test_round_trip_keeps_every_field(key: bytes | None) -> None:
    x = [0.1, -1e-300, 1.7976931348623157e308]
    env, payload = seal(
        mission="exp3", sender=2, kind="state", round=4, seq=7, body={"x": x, "f": 1}, key=key
    )
    spec = SPEC_KEYED if key else SPEC
    got = decode(payload, spec, key_expr="parallax/exp3/state/2")
    assert got == env
    assert got.x == x  # floats survive exactly
    assert (got.tag is not None) == (key is not None)
    assert payload == canonical({**env.fields(), **({"tag": env.tag} if env.tag else {})})


def test_tag_is_hmac_sha256_of_the_canonical_fields() -> None:
    env, payload = seal(mission="exp3", sender=1, kind="status", round=0, seq=1, body={}, key=KEY)
    doc = json.loads(payload)
    tag = doc.pop("tag")
    text = json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()
    assert tag == hmac.new(KEY, text, hashlib.sha256).hexdigest() == env.tag


def test_integer_vectors_are_accepted_as_floats_and_their_tag_still_checks() -> None:
    f = fields(body={"x": [1, 2, 3]})
    f["tag"] = hmac.new(KEY, canonical(f), hashlib.sha256).hexdigest()
    env = decode(json.dumps(f).encode(), SPEC_KEYED)
    assert env.x == [1.0, 2.0, 3.0]
    assert all(type(v) is float for v in env.x)


@pytest.mark.parametrize(
    "payload",
    [
        b"",
        b"\xff\xfe\x00",
        b"not json",
        b"[1, 2]",
        b"42",
        b'"text"',
        b"null",
        b'{"v": 1}',
        b'{"v":1,"v":1,"mission":"exp3","sender":2,"kind":"state","round":0,"seq":1,"body":{}}',
        b"[" * 100_000,
        b" " * (MAX_MESSAGE_BYTES + 1),
    ],
    ids=lambda p: repr(p[:20]),
)
def test_garbage_bytes(payload: bytes) -> None:
    assert rejected(payload) is Reason.GARBAGE


@pytest.mark.parametrize(
    "over",
    [
        {"extra": 1},
        {"sender": "2"},
        {"sender": True},
        {"sender": 2.0},
        {"round": None},
        {"seq": 1.5},
        {"kind": "hello"},
        {"kind": "alive"},
        {"body": [1, 2, 3]},
        {"mission": 5},
        {"tag": "abc"},
        {"tag": 5},
    ],
    ids=str,
)
def test_wrong_shape_is_garbage(over: dict[str, object]) -> None:
    assert rejected(raw(**over)) is Reason.GARBAGE


@pytest.mark.parametrize("missing", ["mission", "sender", "kind", "round", "seq", "body"])
def test_missing_field_is_garbage(missing: str) -> None:
    f = fields()
    del f[missing]
    assert rejected(json.dumps(f).encode()) is Reason.GARBAGE


@pytest.mark.parametrize("v", [0, 2, "1", 1.0, True, None])
def test_wrong_version(v: object) -> None:
    assert rejected(raw(v=v)) is Reason.WRONG_VERSION


def test_a_future_version_with_other_fields_is_still_wrong_version() -> None:
    assert rejected(b'{"v": 2, "whatever": []}') is Reason.WRONG_VERSION


@pytest.mark.parametrize("mission", ["exp4", "", "EXP3"])
def test_wrong_mission(mission: str) -> None:
    assert rejected(raw(mission=mission)) is Reason.WRONG_MISSION


@pytest.mark.parametrize("sender", [0, 4, 77, -1])
def test_non_member(sender: int) -> None:
    assert rejected(raw(sender=sender)) is Reason.NON_MEMBER


@pytest.mark.parametrize(
    "text",
    [
        b'"x":[NaN,0,0]',
        b'"x":[Infinity,0,0]',
        b'"x":[-Infinity,0,0]',
        b'"x":[1e999,0,0]',
        b'"x":[10' + b"0" * 400 + b",0,0]",
        b'"x":[0,0,0],"deep":{"a":[[NaN]]}',
        b'"x":[0,0,0],"t":1e400',
    ],
    ids=lambda t: t.decode()[:30],
)
def test_non_finite_numbers_anywhere_are_bad_values(text: bytes) -> None:
    payload = raw().replace(b'"x": [0.1, -2.5, 3.0]', text)
    assert payload != raw()
    assert rejected(payload) is Reason.BAD_VALUE


@pytest.mark.parametrize(
    "body",
    [
        {},
        {"x": []},
        {"x": [1.0, 2.0]},
        {"x": [1.0, 2.0, 3.0, 4.0]},
        {"x": "1,2,3"},
        {"x": [1.0, "2", 3.0]},
        {"x": [1.0, True, 3.0]},
        {"x": [1.0, None, 3.0]},
        {"x": {"a": 1}},
    ],
    ids=str,
)
def test_vector_of_wrong_shape_is_bad_value(body: dict[str, object]) -> None:
    assert rejected(raw(body=body)) is Reason.BAD_VALUE


def test_commit_is_not_a_kind() -> None:
    """The committed plan is never published on its own key: ``commit`` is garbage."""
    assert "commit" not in KINDS
    assert rejected(raw(kind="commit")) is Reason.GARBAGE
    with pytest.raises(WireError):
        seal(mission="exp3", sender=1, kind="commit", round=0, seq=0, body={"x": [1.0]})


def test_status_and_info_need_no_vector() -> None:
    assert decode(raw(kind="status", body={"phase": "hold"}), SPEC).body == {"phase": "hold"}
    assert decode(raw(kind="info", body={}), SPEC).kind == "info"


@pytest.mark.parametrize("over", [{"round": -1}, {"seq": -5}])
def test_negative_round_or_seq_is_bad_value(over: dict[str, object]) -> None:
    assert rejected(raw(**over)) is Reason.BAD_VALUE


def test_key_expression_must_agree_with_the_envelope() -> None:
    assert decode(raw(), SPEC, key_expr="parallax/exp3/state/2").sender == 2
    assert rejected(raw(), key_expr="parallax/exp3/state/3") is Reason.GARBAGE
    assert rejected(raw(), key_expr="parallax/exp3/commit/2") is Reason.GARBAGE
    assert rejected(raw(), key_expr="parallax/exp3/whatever") is Reason.GARBAGE


def test_with_a_key_a_missing_or_wrong_tag_is_forged() -> None:
    assert rejected(raw(), SPEC_KEYED) is Reason.FORGED
    assert rejected(raw(tag="0" * 64), SPEC_KEYED) is Reason.FORGED
    _, good = seal(
        mission="exp3", sender=2, kind="state", round=4, seq=9, body={"x": [1, 2, 3]}, key=KEY
    )
    assert decode(good, SPEC_KEYED).seq == 9
    # any change to a signed field breaks the tag
    tampered = good.replace(b'"round":4', b'"round":5')
    assert tampered != good
    assert rejected(tampered, SPEC_KEYED) is Reason.FORGED
    # a tag made with another key is forged too
    _, other = seal(
        mission="exp3",
        sender=2,
        kind="state",
        round=4,
        seq=9,
        body={"x": [1, 2, 3]},
        key=b"another-key-of-16-bytes",
    )
    assert rejected(other, SPEC_KEYED) is Reason.FORGED


def test_without_a_key_tags_are_not_required() -> None:
    assert decode(raw(), SPEC).tag is None
    assert decode(raw(tag="a" * 64), SPEC).tag == "a" * 64


def test_seal_refuses_what_it_could_not_send() -> None:
    with pytest.raises(WireError) as err:
        seal(mission="exp3", sender=1, kind="state", round=0, seq=0, body={"x": [float("nan")]})
    assert err.value.reason is Reason.BAD_VALUE
    with pytest.raises(WireError):
        seal(mission="exp3", sender=1, kind="status", round=0, seq=0, body={"o": object()})


def test_replay_guard_needs_strictly_increasing_seq_per_sender_and_kind() -> None:
    guard = ReplayGuard()

    def env(sender: int, kind: str, seq: int):
        return decode(raw(sender=sender, kind=kind, seq=seq, body={"x": [0, 0, 0]}), SPEC)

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


def test_an_integer_with_too_many_digits_is_garbage_not_a_crash() -> None:
    payload = raw().replace(b'"round": 4', b'"round": 1' + b"0" * 5000)
    assert rejected(payload) is Reason.GARBAGE


@pytest.mark.parametrize("body", [{}, {"x": "123"}, {"x": 5}, {"x": [1, "a"]}, {"x": {"a": 1}}])
def test_seal_needs_a_vector_for_state(body: dict[str, object]) -> None:
    with pytest.raises(WireError) as err:
        seal(mission="exp3", sender=1, kind="state", round=0, seq=0, body=body)
    assert err.value.reason is Reason.BAD_VALUE
    assert seal(mission="exp3", sender=1, kind="state", round=0, seq=0, body={"x": (1, 2)})[
        0
    ].x == [1.0, 2.0]
