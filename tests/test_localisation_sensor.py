"""Bearings in: the sensor message's schema, the publisher over Zenoh on loopback into a
node's own session, and the node's intake (bounded, garbage counted)."""

from __future__ import annotations

import json
import math
import threading
import time

import pytest

from links.mesh.bus import MeshConfig
from links.mesh.errors import MeshConfigError
from links.mesh.memory import MemoryNetwork
from links.mesh.sensor import (
    BearingError,
    BearingPublisher,
    BearingReading,
    bearing_key,
    decode_bearing,
    encode_bearing,
)
from links.mesh.zenoh_bus import ZenohBus, zenoh_config
from links.ports import free_loopback_port

GOOD = BearingReading(1765781234.25, 0.78, -0.31, 0.01, 0.02, 47.39, 8.54, 790.0)


def _doc(**change):
    doc = GOOD.to_json()
    doc.update(change)
    return json.dumps(doc).encode()


def test_round_trip_and_key():
    assert decode_bearing(encode_bearing(GOOD)) == GOOD
    assert bearing_key("localise-19", 4) == "parallax-sensor/localise-19/bearing/4"
    with pytest.raises(MeshConfigError):
        bearing_key("a/b", 4)


@pytest.mark.parametrize(
    ("payload", "field"),
    [
        (b"\xff", "bearing"),
        (b"[]", "bearing"),
        (b"x" * 2000, "bearing"),
        (_doc(azimuth_rad=4.0), "azimuth_rad"),
        (_doc(elevation_rad="up"), "elevation_rad"),
        (_doc(sigma_az_rad=0.0), "sigma_az_rad"),
        (_doc(colour=1), "colour"),
        (_doc(position={"lat_deg": 1.0, "lon_deg": 2.0}), "position.alt_amsl_m"),
        (_doc(position={"lat_deg": 91.0, "lon_deg": 2.0, "alt_amsl_m": 3.0}), "position.lat_deg"),
        (b'{"t_s": NaN}', "bearing"),
        (_doc(t_s=True), "t_s"),
    ],
)
def test_bad_messages_name_their_field(payload, field):
    with pytest.raises(BearingError) as err:
        decode_bearing(payload)
    assert err.value.field == field, str(err.value)


def test_missing_key_is_named():
    doc = GOOD.to_json()
    del doc["t_s"]
    with pytest.raises(BearingError, match="t_s: is required"):
        decode_bearing(json.dumps(doc).encode())


def test_publisher_reaches_the_nodes_session_over_zenoh():
    port = free_loopback_port()
    cfg = MeshConfig(mission="localise-19", node_id=4, members=frozenset({4, 5}))
    got: list[bytes] = []
    arrived = threading.Event()

    def on(payload: bytes) -> None:
        got.append(payload)
        arrived.set()

    with ZenohBus(cfg, zenoh_config(listen=[f"tcp/127.0.0.1:{port}"])) as bus:
        bus.subscribe_sensor(bearing_key("localise-19", 4), on)
        with pytest.raises(MeshConfigError):
            bus.subscribe_sensor("parallax/localise-19/state/5", on)  # a mesh key
        with BearingPublisher("localise-19", 4, [f"tcp/127.0.0.1:{port}"]) as pub:
            deadline = time.monotonic() + 10.0
            while not arrived.is_set() and time.monotonic() < deadline:
                pub.publish(GOOD)  # until the subscriber is matched (session start-up)
                arrived.wait(0.2)
        assert got and decode_bearing(got[0]) == GOOD
        # the sensor key is outside the mission's mesh keys: nothing was rejected
        assert sum(bus.rejections().values()) == 0


def test_memory_bus_feeds_the_subscribed_key_only():
    net = MemoryNetwork()
    cfg = MeshConfig(mission="m", node_id=1, members=frozenset({1, 2}))
    seen: list[bytes] = []
    with net, net.attach(cfg) as bus:
        bus.subscribe_sensor(bearing_key("m", 1), seen.append)
        net.put_sensor(bearing_key("m", 1), b"a")
        net.put_sensor(bearing_key("m", 2), b"b")
    assert seen == [b"a"]


def test_localiser_intake_is_bounded_and_counts_garbage():
    from nodeharness import SCENARIOS

    from planner.runtime.node.localiser import QUEUE, Localiser
    from planner.scenario import load_scenario

    sc = load_scenario(SCENARIOS / "localise-19.toml")
    now = [GOOD.t_s]
    loc = Localiser(sc, 1, sc.uav_ids, 18, lambda: now[0])
    for _ in range(QUEUE + 10):
        loc.on_bearing(encode_bearing(GOOD))
    for junk in (b"", b"{", _doc(t_s=GOOD.t_s + 60.0)):  # the last is from the future
        loc.on_bearing(junk)
    assert loc.malformed == 3 and loc.dropped == 10
    field = loc.step()
    assert field["bearings"] == QUEUE and field["malformed"] == 3 and field["dropped"] == 10
    assert len(field["total"]["mass"]) == 9 and math.isfinite(field["total"]["weight"])
    assert len(loc.estimator.bearings) == QUEUE
    # a neighbour's malformed total is ignored, counted
    loc.absorb(2, {"total": {"generation": 0, "count": 1, "mass": [1.0], "weight": 1.0}})
    loc.absorb(2, "garbage")
    assert loc.ignored == 2 and loc.absorbed == 0
