"""The in-memory bus: same interface and validation as Zenoh, with injected faults."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Iterator

import pytest

from links.mesh.bus import MeshConfig
from links.mesh.errors import MeshClosedError, MeshConfigError, MeshTimeoutError, WireError
from links.mesh.memory import MemoryBus, MemoryNetwork
from links.mesh.wire import seal
from planner.core.linkmodel import SeededLinkModel

KEY = b"k" * 16
MEMBERS = frozenset({1, 2, 3})


def cfg(node: int, **kw: object) -> MeshConfig:
    return MeshConfig("m", node, MEMBERS, dim=2, key=KEY, **kw)  # type: ignore[arg-type]


@pytest.fixture
def net() -> Iterator[MemoryNetwork]:
    with MemoryNetwork(seed=3) as n:
        yield n


@pytest.fixture
def trio(net: MemoryNetwork) -> Iterator[tuple[MemoryBus, MemoryBus, MemoryBus]]:
    buses = tuple(net.attach(cfg(i)) for i in (1, 2, 3))
    try:
        yield buses  # type: ignore[misc]
    finally:
        for b in buses:
            b.close()


def wait_until(condition: Callable[[], bool], timeout_s: float = 30.0) -> None:
    """Spin until ``condition()`` holds; the timeout only guards against a hang."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not met"


def drain_all(bus: MemoryBus, timeout: float = 0.05) -> list:
    out, got = [], bus.receive(timeout)
    while got:
        out += got
        got = bus.receive(timeout)
    return out


def test_publish_reaches_the_others_not_oneself(trio) -> None:
    a, b, c = trio
    sent = a.publish("state", 0, {"x": [1.0, 2.0]})
    for other in (b, c):
        (got,) = other.receive(0.5)
        assert got == sent and got.x == [1.0, 2.0]
    assert a.receive(0.0) == []
    assert a.stats().messages_sent == 1 and b.stats().inbox.accepted == 1


def test_liveliness_follows_attach_close_and_partitions(net: MemoryNetwork, trio) -> None:
    a, b, c = trio
    assert a.alive() == {2, 3} and a.wait_for_peers({2, 3}, 0.1)
    net.partition({1}, {2, 3})
    assert a.alive() == set() and b.alive() == {3}
    assert not a.wait_for_peers({2}, 0.05)
    net.heal()
    assert a.alive() == {2, 3}
    c.close()
    assert a.alive() == {2} and b.alive() == {1}


def test_partition_blocks_both_directions_until_healed(net: MemoryNetwork, trio) -> None:
    a, b, c = trio
    net.partition({1}, {2, 3})
    a.publish("state", 0, {"x": [0, 0]})
    b.publish("state", 0, {"x": [0, 0]})
    assert drain_all(a) == [] and [e.sender for e in drain_all(c)] == [2]
    assert drain_all(b) == []
    net.heal()
    a.publish("state", 1, {"x": [0, 0]})
    assert [e.sender for e in b.receive(0.5)] == [1]


def test_loss_is_per_direction(net: MemoryNetwork, trio) -> None:
    a, b, _ = trio
    net.set_loss(1, 2, 0.5)
    n, heard_by_a, heard_by_b = 400, 0, 0
    for k in range(n):
        a.publish("state", k, {"x": [0, 0]})
        b.publish("state", k, {"x": [0, 0]})
        if k % 32 == 31:  # well within each sender's queue
            heard_by_b += sum(e.sender == 1 for e in drain_all(b, 0.0))
            heard_by_a += sum(e.sender == 2 for e in drain_all(a, 0.0))
    heard_by_b += sum(e.sender == 1 for e in drain_all(b))
    heard_by_a += sum(e.sender == 2 for e in drain_all(a))
    assert heard_by_a == n  # the reverse direction is untouched
    # binomial(400, 0.5): sd = 10; seeded, so this is a check of the mechanism not luck
    assert abs(heard_by_b - n / 2) <= 50


def test_delay_holds_messages_back_and_keeps_their_order(net: MemoryNetwork, trio) -> None:
    a, b, _ = trio
    net.set_delay(0.2, 1, 2)
    for k in range(20):
        a.publish("state", k, {"x": [k, 0]})
    assert b.receive(0.0) == []  # nothing before the delay
    got = []
    while len(got) < 20:
        more = b.receive(2.0)
        assert more, "delayed messages never came"
        got += more
    assert [e.round for e in got] == list(range(20))  # per-link order kept
    assert b.rejections()["replayed"] == 0


def test_link_model_is_applied_on_receipt_and_counted(net: MemoryNetwork) -> None:
    model = SeededLinkModel(9, 0.3)
    buses = [net.attach(cfg(i, link_model=model)) for i in (1, 2, 3)]
    try:
        rounds = 60
        for k in range(rounds):
            for bus in buses:
                bus.publish("state", k, {"x": [0, 0]})
        for bus in buses:
            me = bus.config.node_id
            heard = {(e.sender, e.round) for e in drain_all(bus)}
            expected = {
                (s, k) for s in MEMBERS - {me} for k in range(rounds) if model.accepts(s, me, k)
            }
            assert heard == expected
            assert bus.rejections()["dropped_by_link_model"] == 2 * rounds - len(expected)
    finally:
        for bus in buses:
            bus.close()


def test_injected_bad_messages_are_counted_and_do_not_stop_delivery(
    net: MemoryNetwork, trio
) -> None:
    a, b, _ = trio
    _, good = seal(
        mission="m", sender=1, kind="state", round=0, seq=10, body={"x": [1, 2]}, key=KEY
    )
    _, unsigned = seal(mission="m", sender=1, kind="state", round=0, seq=11, body={"x": [1, 2]})
    net.inject("parallax/m/state/1", b"\x00garbage")
    net.inject("parallax/m/state/1", good)
    net.inject("parallax/m/state/1", good)  # replay
    net.inject("parallax/m/state/1", unsigned)  # forged
    net.inject("parallax/m/state/3", good)  # key does not match the envelope
    a.publish("state", 1, {"x": [3, 4]})
    got = drain_all(b)
    assert [(e.sender, e.round) for e in got] == [(1, 0), (1, 1)]
    r = b.rejections()
    assert (r["garbage"], r["replayed"], r["forged"]) == (2, 1, 1)


def test_get_info_answers_and_times_out(net: MemoryNetwork, trio) -> None:
    a, b, _ = trio
    b.set_info({"id": 2, "battery": 0.9})
    assert a.get_info(2, timeout=0.5) == {"id": 2, "battery": 0.9}
    net.partition({1}, {2, 3})
    with pytest.raises(MeshTimeoutError):
        a.get_info(2, timeout=0.05)


def test_inbox_ring_drops_the_oldest(net: MemoryNetwork) -> None:
    a = net.attach(cfg(1))
    b = net.attach(cfg(2, inbox_capacity=4))
    try:
        for k in range(10):
            a.publish("state", k, {"x": [0, 0]})
        assert [e.round for e in b.receive(0.1)] == [6, 7, 8, 9]
        assert b.stats().inbox.overflowed == 6
    finally:
        a.close()
        b.close()


def test_areceive_wakes_on_a_message_and_on_timeout(trio) -> None:
    a, b, _ = trio

    async def main() -> tuple[list, list, float]:
        empty_t0 = time.monotonic()
        empty = await b.areceive(0.05)
        waited = time.monotonic() - empty_t0
        task = asyncio.create_task(b.areceive(5.0))
        await asyncio.sleep(0.01)
        a.publish("state", 3, {"x": [0, 0]})
        return empty, await task, waited

    empty, got, waited = asyncio.run(main())
    assert empty == [] and waited >= 0.04
    assert [e.round for e in got] == [3]


def test_publish_refuses_bad_input_and_closed_bus(net: MemoryNetwork, trio) -> None:
    a, _, _ = trio
    with pytest.raises(WireError):
        a.publish("state", 0, {"x": [1.0]})  # dim 2
    with pytest.raises(WireError):
        a.publish("state", 0, {"x": [1.0, float("inf")]})
    with pytest.raises(MeshConfigError):
        a.publish("info", 0, {})
    with pytest.raises(MeshConfigError):
        a.publish("state", -1, {"x": [0, 0]})
    a.close()
    a.close()  # idempotent
    with pytest.raises(MeshClosedError):
        a.publish("state", 0, {"x": [0, 0]})
    with pytest.raises(MeshClosedError):
        a.receive(0.0)


def test_observer_hears_but_does_not_publish_or_count_as_member(net: MemoryNetwork, trio) -> None:
    a, _, _ = trio
    obs = net.attach(MeshConfig("m", 100, MEMBERS, key=KEY, observer=True))
    try:
        assert obs.alive() == {1, 2, 3} and a.alive() == {2, 3}
        a.publish("status", 0, {"phase": "rounds"})
        assert [e.kind for e in obs.receive(0.5)] == ["status"]
        with pytest.raises(MeshConfigError):
            obs.publish("status", 0, {})
    finally:
        obs.close()


@pytest.mark.parametrize(
    "kw",
    [
        {"node_id": 4},
        {"members": frozenset()},
        {"key": b"short"},
        {"dim": 0},
        {"mission": "a/b"},
        {"inbox_capacity": 0},
    ],
    ids=str,
)
def test_mesh_config_is_validated(kw: dict[str, object]) -> None:
    base: dict[str, object] = {"mission": "m", "node_id": 1, "members": MEMBERS}
    base.update(kw)
    with pytest.raises(MeshConfigError):
        MeshConfig(**base)  # type: ignore[arg-type]


def test_a_restarted_node_is_not_taken_for_a_replayer(net: MemoryNetwork, trio) -> None:
    a, b, _ = trio
    first = a.publish("state", 5, {"x": [0, 0]})
    assert b.receive(0.5)
    a.close()
    wait_until(lambda: time.time_ns() // 1000 > first.seq)  # the wall clock has moved on
    a2 = net.attach(cfg(1))
    try:
        again = a2.publish("state", 0, {"x": [0, 0]})  # starts over at round 0
        assert again.seq > first.seq
        assert [e.seq for e in b.receive(0.5)] == [again.seq]
        assert b.rejections()["replayed"] == 0
    finally:
        a2.close()


def test_last_heard_tracks_each_peer(trio) -> None:
    a, b, c = trio
    t0 = time.monotonic()
    a.publish("status", 0, {})
    b.receive(0.5)
    heard = b.last_heard()
    assert set(heard) == {1} and heard[1] >= t0
    c.publish("status", 0, {})
    b.receive(0.5)
    assert set(b.last_heard()) == {1, 3}


def test_listen_to_filters_vector_messages_by_key_before_decoding(
    trio: tuple[MemoryBus, MemoryBus, MemoryBus],
) -> None:
    a, b, c = trio
    c.listen_to({1})  # node 3 hears node 1's consensus traffic, not node 2's
    a.publish("state", 0, {"x": [1.0, 2.0]})
    b.publish("state", 0, {"x": [3.0, 4.0]})
    b.publish("status", 0, {"phase": "planning"})
    got = c.receive(1.0)
    deadline = time.monotonic() + 30.0  # only guards against a hang
    while len(got) < 2 and time.monotonic() < deadline:
        got += c.receive(0.1)
    assert sorted((e.sender, e.kind) for e in got) == [(1, "state"), (2, "status")]
    stats = c.stats().inbox
    assert stats.filtered == 1
    assert sum(c.rejections().values()) == 0  # filtering is not a rejection
    c.listen_to(None)
    b.publish("state", 1, {"x": [5.0, 6.0]})
    got = c.receive(1.0)
    assert [(e.sender, e.round) for e in got] == [(2, 1)]
