"""The Zenoh bus: the configuration builder, sessions in one process, and real node
processes on loopback exchanging rounds, under a link model, and under attack."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from meshprobe import ProbeProcess

from links.mesh.bus import MeshConfig
from links.mesh.errors import MeshConfigError, MeshTimeoutError
from links.mesh.zenoh_bus import ZenohBus, is_loopback_endpoint, zenoh_config
from links.ports import free_loopback_port
from planner.core.linkmodel import SeededLinkModel

KEY_HEX = "00112233445566778899aabbccddeeff"
REASONS = (
    "oversized",
    "garbage",
    "wrong_version",
    "wrong_mission",
    "non_member",
    "bad_value",
    "forged",
    "impersonated",
    "replayed",
    "dropped_by_link_model",
)


def get(conf: zenoh.Config, key: str) -> object:
    return json.loads(conf.get_json(key))


# -- configuration --------------------------------------------------------------------


def test_default_config_is_loopback_peer_without_multicast() -> None:
    conf = zenoh_config()
    assert get(conf, "mode") == "peer"
    assert get(conf, "scouting/multicast/enabled") is False
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:0"]
    assert get(conf, "connect/endpoints") == []
    assert get(conf, "scouting/gossip/enabled") is True


def test_config_takes_explicit_loopback_endpoints() -> None:
    conf = zenoh_config(
        listen=["tcp/127.0.0.1:7001"],
        connect=["tcp/127.0.0.1:7002", "tcp/[::1]:7003"],
        gossip=False,
    )
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7001"]
    assert get(conf, "connect/endpoints") == ["tcp/127.0.0.1:7002", "tcp/[::1]:7003"]
    assert get(conf, "scouting/gossip/enabled") is False


@pytest.mark.parametrize(
    "endpoint",
    ["tcp/0.0.0.0:0", "tcp/[::]:0", "tcp/192.168.1.5:7447", "tcp/localhost:7447", "udp/10.0.0.1:1"],
)
def test_non_loopback_endpoints_need_an_explicit_opt_in(endpoint: str) -> None:
    assert not is_loopback_endpoint(endpoint)
    with pytest.raises(MeshConfigError) as err:
        zenoh_config(connect=[endpoint])
    assert err.value.field == "connect[0]"
    with pytest.raises(MeshConfigError):
        zenoh_config(listen=[endpoint])
    # the field: allowed when asked for (the config is only built, never opened here)
    conf = zenoh_config(connect=[endpoint], allow_non_loopback=True)
    assert get(conf, "connect/endpoints") == [endpoint]
    assert get(conf, "scouting/multicast/enabled") is False


@pytest.mark.parametrize("endpoint", ["127.0.0.1:7447", "tcp/127.0.0.1", "tcp/127.0.0.1:x", ""])
def test_malformed_endpoints_are_refused(endpoint: str) -> None:
    with pytest.raises(MeshConfigError):
        zenoh_config(connect=[endpoint], allow_non_loopback=True)


def test_config_file_is_taken_as_written_and_completed_with_safe_defaults(tmp_path: Path) -> None:
    path = tmp_path / "field.json5"
    path.write_text('{ connect: { endpoints: ["tcp/10.1.0.2:7447"] }, /* radio */ }')
    conf = zenoh_config(config_file=path)
    assert get(conf, "connect/endpoints") == ["tcp/10.1.0.2:7447"]
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:0"]
    assert get(conf, "scouting/multicast/enabled") is False
    assert get(conf, "mode") == "peer"
    path.write_text("{ scouting: { multicast: { enabled: true } } }")
    assert get(zenoh_config(config_file=path), "scouting/multicast/enabled") is True
    path.write_text("{ conect: {} }")  # misspelt: Zenoh refuses it
    with pytest.raises(MeshConfigError):
        zenoh_config(config_file=path)


# -- sessions in this process ---------------------------------------------------------


@pytest.fixture
def pair() -> Iterator[tuple[ZenohBus, ZenohBus, str]]:
    """Nodes 1 and 2 of mission "zt", connected; and node 1's listen endpoint."""
    port = free_loopback_port()
    members = frozenset({1, 2})
    key = bytes.fromhex(KEY_HEX)
    a = ZenohBus(
        MeshConfig("zt", 1, members, dim=2, key=key),
        zenoh_config(listen=[f"tcp/127.0.0.1:{port}"]),
    )
    try:
        b = ZenohBus(
            MeshConfig("zt", 2, members, dim=2, key=key),
            zenoh_config(connect=[f"tcp/127.0.0.1:{port}"]),
        )
        try:
            assert a.wait_for_peers({2}, 10.0) and b.wait_for_peers({1}, 10.0)
            yield a, b, f"tcp/127.0.0.1:{port}"
        finally:
            b.close()
    finally:
        a.close()


def test_two_sessions_exchange_messages_but_never_hear_themselves(pair) -> None:
    a, b, _ = pair
    sent = [a.publish("state", k, {"x": [k, 0.5]}) for k in range(5)]
    got = []
    while len(got) < 5 and (more := b.receive(5.0)):
        got += more
    assert got == sent
    assert a.receive(0.2) == []  # own puts are not delivered back
    assert a.inbox.stats().from_self == 0
    b.publish("status", 5, {"phase": "planning", "digest": "abc"})
    (c,) = a.receive(5.0)
    assert (c.kind, c.sender, c.body["digest"]) == ("status", 2, "abc")


def test_info_queryable_and_liveliness_leave(pair) -> None:
    a, b, _ = pair
    b.set_info({"id": 2, "vehicle": "udpin://127.0.0.1:14540"})
    assert a.get_info(2, timeout=5.0) == {"id": 2, "vehicle": "udpin://127.0.0.1:14540"}
    assert a.get_info(2, timeout=5.0)["id"] == 2  # a second answer is not a replay
    assert a.rejections()["replayed"] == 0
    with pytest.raises(MeshTimeoutError):
        a.get_info(7, timeout=0.2)
    b.close()
    # the token disappears once the session is gone
    for _ in range(100):
        if 2 not in a.alive():
            break
        a.receive(0.05)
    assert 2 not in a.alive()


def test_an_observer_hears_everything_and_is_not_a_member(pair) -> None:
    a, b, endpoint = pair
    obs_cfg = MeshConfig("zt", 50, frozenset({1, 2}), key=bytes.fromhex(KEY_HEX), observer=True)
    with ZenohBus(obs_cfg, zenoh_config(connect=[endpoint])) as obs:
        assert obs.wait_for_peers({1, 2}, 10.0)
        for _ in range(50):  # wait until both see the observer's subscriber
            a.publish("status", 0, {"phase": "waiting"})
            if obs.receive(0.1):
                break
        b.publish("status", 1, {"phase": "rounds"})
        got = []
        while not any(e.sender == 2 and e.round == 1 for e in got) and (more := obs.receive(5.0)):
            got += more
        assert any(e.sender == 2 and e.body == {"phase": "rounds"} for e in got)
        replies = list(a._session.liveliness().get("parallax/zt/alive/*", timeout=2.0))
        tokens = sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)
        assert tokens == ["parallax/zt/alive/1", "parallax/zt/alive/2"]  # none for the observer
        with pytest.raises(MeshConfigError):
            obs.publish("status", 0, {})


def test_raw_garbage_is_counted_by_the_receiver(pair) -> None:
    a, b, _ = pair
    a.put_raw("parallax/zt/state/1", b"\x00\x01")
    a.put_raw("parallax/zt/elsewhere", b"{}")
    a.publish("state", 0, {"x": [0, 0]})  # sent after the garbage: arrives after it
    assert [e.round for e in b.receive(5.0)] == [0]
    assert b.rejections()["garbage"] == 2


def test_a_node_subscribes_only_to_the_senders_it_listens_to() -> None:
    """With vector_from, Zenoh does not even deliver other senders' consensus messages."""
    port = free_loopback_port()
    members = frozenset({1, 2, 3})
    ep = f"tcp/127.0.0.1:{port}"
    cfg1 = MeshConfig(
        "zs", 1, members, vector_from=frozenset({3}), filter_kinds=frozenset({"state"})
    )
    with (
        ZenohBus(cfg1, zenoh_config(listen=[ep])) as a,
        ZenohBus(MeshConfig("zs", 2, members), zenoh_config(connect=[ep])) as b,
        ZenohBus(MeshConfig("zs", 3, members), zenoh_config(connect=[ep])) as c,
    ):
        assert a.wait_for_peers({2, 3}, 10.0)
        for _ in range(100):  # until a's subscribers are known to c
            c.publish("state", 0, {"x": [0.0]})
            if a.receive(0.1):
                break
        for k in range(1, 4):
            b.publish("state", k, {"x": [float(k)]})
            b.publish("status", k, {"phase": "planning"})  # status is not filtered here
            c.publish("state", k, {"x": [float(k)]})
        got: list = []
        while len(got) < 6 and (more := a.receive(3.0)):
            got += more
        assert sorted({(e.sender, e.kind) for e in got}) == [(2, "status"), (3, "state")]
        assert a.stats().inbox.filtered == 0  # nothing unwanted reached the session
        a.listen_to({2, 3}, ("state", "status"))
        for _ in range(100):
            b.publish("state", 9, {"x": [9.0]})
            if any(e.sender == 2 and e.kind == "state" for e in a.receive(0.1)):
                break
        else:
            pytest.fail("node 1 never heard node 2 after listening to it")


# -- separate node processes ------------------------------------------------------------


@pytest.fixture
def procs() -> Iterator[list[ProbeProcess]]:
    started: list[ProbeProcess] = []
    try:
        yield started
    finally:
        for p in started:
            p.stop()


def spawn_mesh(
    procs: list[ProbeProcess], ids: list[int], extra: list[str], *, mission: str
) -> list[ProbeProcess]:
    """Node ``ids[0]`` listens on a known port; the others listen on port 0 and connect
    to it; gossip joins them into a full mesh."""
    port = free_loopback_port()
    members = ",".join(map(str, ids))
    out = []
    for i, node in enumerate(ids):
        where = (
            ["--listen", f"tcp/127.0.0.1:{port}"]
            if i == 0
            else ["--connect", f"tcp/127.0.0.1:{port}"]
        )
        p = ProbeProcess(
            ["peer", "--mission", mission, "--id", str(node), "--members", members, *where, *extra]
        )
        procs.append(p)
        out.append(p)
    return out


def test_four_node_processes_exchange_every_round(procs) -> None:
    ids, rounds = [1, 2, 3, 4], 30
    extra = ["--rounds", str(rounds), "--key-hex", KEY_HEX, "--hold"]
    nodes = spawn_mesh(procs, ids, extra, mission="p4")
    for n in nodes:  # --hold: stay until every node is done, so every info query finds
        n.event("rounds_done", 60.0)  # its peer still running
    for n in nodes:
        n.send("{}")
    reports = [n.event("report", 60.0) for n in nodes]
    for rep in reports:
        me = rep["id"]
        others = [str(i) for i in ids if i != me]
        assert rep["round_timeouts"] == 0
        assert rep["heard"] == {o: list(range(rounds)) for o in others}
        assert rep["x_errors"] == 0
        assert rep["rejections"] == dict.fromkeys(REASONS, 0)
        assert rep["sent"] == rounds + 1  # states + the final status
        assert {o: rep["info"][o]["id"] for o in others} == {o: int(o) for o in others}
    # every node came from its own process, with its own Zenoh session
    assert len({r["zid"] for r in reports}) == 4
    assert len({r["info"][o]["pid"] for r in reports for o in r["info"]}) == 4
    for n in nodes:
        assert n.wait(30.0) == 0


def test_processes_apply_the_seeded_link_model_exactly(procs) -> None:
    ids, rounds, seed, p = [1, 2, 3], 40, 11, 0.3
    model = SeededLinkModel(seed, p)
    extra = ["--rounds", str(rounds), "--seed", str(seed), "--p-drop", str(p)]
    extra += ["--round-timeout", "1.0", "--hold"]
    nodes = spawn_mesh(procs, ids, extra, mission="lm")
    for n in nodes:
        n.event("rounds_done", 60.0)
    for n in nodes:
        n.send("{}")
    asymmetric = 0
    for n in nodes:
        rep = n.event("report", 30.0)
        me = rep["id"]
        dropped = 0
        for s in ids:
            if s == me:
                continue
            expected = [k for k in range(rounds) if model.accepts(s, me, k)]
            assert rep["heard"][str(s)] == expected
            # the final status (round `rounds`) goes through the model too
            dropped += sum(not model.accepts(s, me, k) for k in range(rounds + 1))
            asymmetric += sum(
                model.accepts(s, me, k) != model.accepts(me, s, k) for k in range(rounds)
            )
        assert rep["rejections"]["dropped_by_link_model"] == dropped
        assert rep["rejections"]["garbage"] == 0
    assert asymmetric > 0  # the run did see one-way links


def test_nodes_count_garbage_forged_and_replayed_messages_and_keep_going(procs) -> None:
    ids, rounds = [1, 2, 3], 20
    extra = ["--rounds", str(rounds), "--key-hex", KEY_HEX, "--hold", "--heartbeat", "0.1"]
    nodes = spawn_mesh(procs, ids, extra, mission="adv")
    for n in nodes:
        n.event("ready", 60.0)
    port_args = nodes[0].argv[nodes[0].argv.index("--listen") + 1]
    argv = ["adversary", "--mission", "adv", "--id", "66", "--members", "1,2,3"]
    adversary = ProbeProcess([*argv, "--connect", port_args])
    procs.append(adversary)
    shot = adversary.event("injected", 60.0)
    assert shot["joined"]
    assert sorted(shot["replayed_senders"]) == ids
    injected = shot["injected"]
    assert set(injected) == {
        "garbage",
        "oversized",
        "wrong_version",
        "wrong_mission",
        "non_member",
        "forged",
        "replayed",
    }
    expected = {}
    for n, me in zip(nodes, ids, strict=True):
        n.event("rounds_done", 60.0)
        want = dict(injected)
        want["replayed"] = sum(s != me for s in shot["replayed_senders"])
        expected[me] = want
        n.send(json.dumps(want))
    for n, me in zip(nodes, ids, strict=True):
        rep = n.event("report", 30.0)
        got = {k: v for k, v in rep["rejections"].items() if v}
        assert got == expected[me]
        assert rep["heard"] == {str(o): list(range(rounds)) for o in ids if o != me}
        assert rep["x_errors"] == 0
    adversary.close_stdin()
    assert adversary.wait(30.0) == 0
    for n in nodes:
        assert n.wait(30.0) == 0


def test_a_busy_port_is_a_mesh_error_and_a_late_seed_is_still_joined() -> None:
    import socket

    from links.mesh.errors import MeshError

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        with pytest.raises(MeshError, match="cannot open the Zenoh session"):
            ZenohBus(
                MeshConfig("zt", 1, frozenset({1})), zenoh_config(listen=[f"tcp/127.0.0.1:{busy}"])
            )
    # a node may start before the peer it connects to: Zenoh keeps retrying
    port = free_loopback_port()
    members = frozenset({1, 2})
    early = ZenohBus(MeshConfig("zt", 2, members), zenoh_config(connect=[f"tcp/127.0.0.1:{port}"]))
    try:
        seed = ZenohBus(
            MeshConfig("zt", 1, members), zenoh_config(listen=[f"tcp/127.0.0.1:{port}"])
        )
        try:
            assert early.wait_for_peers({1}, 20.0) and seed.wait_for_peers({2}, 20.0)
        finally:
            seed.close()
    finally:
        early.close()


def test_an_oversized_put_is_counted_without_being_read(pair) -> None:
    from links.mesh.wire import MAX_MESSAGE_BYTES

    a, b, _ = pair
    a.put_raw("parallax/zt/state/1", b"PX" + bytes(MAX_MESSAGE_BYTES))
    a.publish("state", 0, {"x": [0, 0]})  # after the big one: arrives after it
    assert [e.round for e in b.receive(5.0)] == [0]
    assert b.rejections()["oversized"] == 1
    assert zenoh_config().get_json("transport/link/rx/max_message_size") == str(
        4 * MAX_MESSAGE_BYTES
    )


def test_a_same_host_peer_cannot_hand_over_shared_memory_past_the_reassembly_cap(pair) -> None:
    """A sender that keeps Zenoh's shared memory on (an outsider on the same host): a
    1 MiB put would travel as a shared-memory segment the receiver maps (+22 MB of RSS
    per node under the flood, past ``max_message_size``). The receiver's config turns
    shared memory off, so the put goes over TCP and Zenoh drops it at its reassembly cap
    before any of it reaches the process; one just over the wire's cap is still counted."""
    from links.mesh.wire import MAX_MESSAGE_BYTES

    _, b, endpoint = pair
    assert get(zenoh_config(), "transport/shared_memory/enabled") is False
    conf = zenoh_config(connect=[endpoint])
    conf.insert_json5("transport/shared_memory/enabled", "true")
    with zenoh.open(conf) as outsider:
        key = "parallax/zt/state/1"
        for size in (1 << 20, 2 * MAX_MESSAGE_BYTES):  # in this order, on one link
            outsider.put(key, b"PX" + bytes(size), congestion_control=zenoh.CongestionControl.BLOCK)
        for _ in range(50):  # the 128 KiB put arrives (a bounded wait, not a settling)
            if b.rejections()["oversized"]:
                break
            b.receive(0.1)
    assert b.rejections()["oversized"] == 1  # the 128 KiB one; the 1 MiB, sent first, never
