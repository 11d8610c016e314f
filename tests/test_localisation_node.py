"""The closed loop on real nodes in one process (tests/inprocess.py): bearings in on each
node's own session, the estimate agreed through the authenticated statuses under loss,
garbage bearings counted, the leader's re-plan carried out by every node."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from inprocess import Formation
from test_localisation_swarm import _six

from links.mesh.sensor import BearingReading, bearing_key, encode_bearing
from planner.core import localisation as loc
from planner.core.frames import enu_to_geodetic
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
KEY = b"k" * 32
pytestmark = pytest.mark.slow


def _scenario(path=None):
    sc = load_scenario(path or SCENARIOS / "localise-19.toml")
    spec = dataclasses.replace(
        sc.localisation,
        decide_period_s=2.0,
        replan=dataclasses.replace(sc.localisation.replan, min_interval_s=15.0),
    )
    return dataclasses.replace(sc, localisation=spec)


def _reading(truth, sensor_enu, t, rng, sigma, origin):
    (az,), (el,) = loc.azel(sensor_enu[None, :], truth.at(t)[None, :])
    lat, lon, alt = enu_to_geodetic(sensor_enu, origin)
    return BearingReading(
        t_s=t,
        azimuth_rad=float(math.remainder(az + sigma * rng.standard_normal(), 2 * math.pi)),
        elevation_rad=float(el + sigma * rng.standard_normal()),
        sigma_az_rad=sigma,
        sigma_el_rad=sigma,
        lat_deg=float(lat),
        lon_deg=float(lon),
        alt_amsl_m=float(alt),
    )


def _sensors(form, truth, rng, seconds, garbage_to=None):
    """A script: every virtual second each node's driver publishes a bearing from where
    the node's current plan puts its UAV (no vehicles here)."""

    async def script(f):
        await f.until(lambda f: all(f.nodes[i].plan is not None for i in f.ids))
        t_end = f.now + seconds
        while f.now < t_end:
            for uid, node in f.nodes.items():
                slot = np.array(node.plan.uav(uid).enu_m)
                r = _reading(truth, slot, f.now, rng, 0.01, f.scenario.origin)
                f.network.put_sensor(bearing_key(f.scenario.name, uid), encode_bearing(r))
            if garbage_to is not None:
                key = bearing_key(f.scenario.name, garbage_to)
                for junk in (b"\xff\x00", b"{}", b'{"t_s": NaN}', b"x" * 5000):
                    f.network.put_sensor(key, junk)
            await f.until(lambda f, t=f.now + 1.0: f.now >= t)
        f.finished = True

    return script


def test_nodes_agree_on_the_emitter_and_replan_around_it(tmp_path):
    sc = _scenario(_six(tmp_path))  # six UAVs: the same code paths, a third of the time
    truth = sc.localisation.simulator.emitter
    form = Formation(sc, tmp_path, key=KEY, link_loss=0.3)
    form.finished = False
    rng = np.random.default_rng(4)
    form.run(until=lambda f: f.finished, script=_sensors(form, truth, rng, 60.0, garbage_to=3))
    fields = {i: form.status(i).emitter for i in form.ids}
    est = np.array([fields[i]["enu_m"] for i in form.ids])
    sd = fields[1]["sqrt_trace_m"]
    err = np.linalg.norm(est - truth.at(form.now), axis=1)
    assert np.all(err < 5 * sd), (err, sd)
    assert np.max(np.linalg.norm(est - est[0], axis=1)) < sd  # every node: the same estimate
    assert fields[3]["malformed"] >= 4 * 50 and form.status(3).error is None
    assert all(fields[i]["bearings"] >= 55 for i in form.ids)
    # the leader announced a re-plan around the estimate; every node carried it out
    assert all(form.status(i).replans >= 1 for i in form.ids)
    digests = {form.status(i).plan_digest for i in form.ids}
    assert len(digests) == 1
    plan = form.plan(5)
    assert plan["epoch"] >= 1
    centre = np.array(plan["target_enu_m"])
    assert np.linalg.norm(centre[:2] - np.array(truth.enu_m[:2])) < 100.0


def test_a_killed_node_survivors_agree_and_replan_without_it(tmp_path):
    sc = _scenario()
    truth = sc.localisation.simulator.emitter
    form = Formation(sc, tmp_path, key=KEY, peer_timeout_s=2.0)
    form.finished = False
    rng = np.random.default_rng(5)
    sensors = _sensors(form, truth, rng, 60.0)

    async def script(f):
        async def killer():
            await f.until(lambda f: all(f.nodes[i].plan is not None for i in f.ids))
            t = f.now + 20.0
            await f.until(lambda f: f.now >= t)
            f.kill(12)
            f.nodes.pop(12)

        import asyncio

        await asyncio.gather(killer(), sensors(f))

    form.run(until=lambda f: f.finished, script=script)
    alive = [i for i in form.ids if i != 12]
    assert all(form.status(i).members == alive for i in alive)
    fields = {i: form.status(i).emitter for i in alive}
    est = np.array([fields[i]["enu_m"] for i in alive])
    sd = fields[1]["sqrt_trace_m"]
    assert np.max(np.linalg.norm(est - est[0], axis=1)) < sd
    assert np.linalg.norm(est[0] - truth.at(form.now)) < 5 * sd
    # the leader re-planned without UAV 12 and every survivor carried it out
    plans = [form.plan(i) for i in alive]
    assert len({json.dumps(p["x"]) for p in plans}) == 1
    assert 12 not in {u["id"] for u in plans[0]["uavs"]}
