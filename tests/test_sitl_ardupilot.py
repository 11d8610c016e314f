"""Real ArduPilot 4.7 SITL (``../shared/sitl/ardupilot`` or ``$PARALLAX_SITL_DIR``).

``sitl_configs/ardupilot/launch.sh copter 6 5`` as a user runs it (instances from 20
on) starts six copters; on them: every parameter name of the files is read back; six
``parallax node``s with ``--position vehicle`` commit one plan, upload and verify, from a
cold start (read back independently); ``upload_formation.sh`` uploads to each;
both backends upload; a copter flies its mission at speed-up 5 until it holds its slot;
a restarted node's check finds the flying mission matches; killing one instance ends
the launcher with status 1. A plane (instance 27) loiters around its slot. Figures are printed (run
with ``-s``) and recorded in docs/sitl.md.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from nodeharness import SCENARIOS, NodeFormation
from sitl import (
    FIRST_ARDUPILOT,
    PLANE_INSTANCE,
    ROOT,
    Client,
    launch,
    read_parm_file,
    require,
    watch_hold,
)

from links.mavlink.codec import dialect
from links.mavlink.items import canonical_frame

pytestmark = pytest.mark.slow
M = dialect
PARALLAX = [sys.executable, "-m", "planner.cli"]
CONFIGS = ROOT / "sitl_configs" / "ardupilot"
ORIGIN = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}


def port(uav: int, serial: int = 0, first: int = FIRST_ARDUPILOT) -> int:
    return 5760 + 10 * (first + uav - 1) + (2 if serial else 0)


def near_plan(path: Path, plan_uav, slots: dict[int, tuple[float, float, float]]) -> Path:
    """A plan whose slots are a few hundred metres from the origin (a short flight)."""
    doc = {
        "origin": dict(ORIGIN),
        "target_enu_m": [0.0, 600.0, 0.0],
        "uavs": [plan_uav(uid, enu, 0) for uid, enu in slots.items()],
    }
    path.write_text(json.dumps(doc))
    return path


def upload(*args: str, timeout_s: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*PARALLAX, "upload", *args], capture_output=True, text=True, timeout=timeout_s, check=False
    )


@pytest.fixture(scope="module")
def copters(tmp_path_factory):
    """``launch.sh copter 6 5``: six copters at speed-up 5, instances 20…25."""
    require("ardupilot", "arducopter")
    work = tmp_path_factory.mktemp("copters")
    env = {"PARALLAX_SITL_FIRST_INSTANCE": str(FIRST_ARDUPILOT)}
    with launch("ardupilot/launch.sh", "copter", "6", "5", env=env, workdir=work) as launcher:
        launcher.read_until(r"all 6 instances listening", 120.0)
        yield launcher


def test_launch_starts_six_listening_instances_with_their_ids(copters) -> None:
    lines = [ln for ln in copters.lines if ln.startswith("UAV ")]
    assert len(lines) == 6 and len(copters.pids) == 6
    for k, line in enumerate(lines, start=1):
        assert line.startswith(f"UAV {k}: sysid {k}, instance {FIRST_ARDUPILOT + k - 1}")
        assert f"tcp:127.0.0.1:{port(k)}" in line


def test_every_parameter_of_the_files_is_known_and_set(copters) -> None:
    """ArduPilot ignores unknown names silently: each is read back over MAVLink (on
    SERIAL0: SERIAL1 opens only once a first client has started the simulation)."""
    wanted = {
        **read_parm_file(CONFIGS / "copter.parm"),
        **read_parm_file(CONFIGS / "vehicles" / "uav03.parm"),
    }
    client = Client(f"tcp:127.0.0.1:{port(3)}")
    try:
        got = {name: client.param(name) for name in wanted}
    finally:
        client.close()
    unknown = sorted(n for n, v in got.items() if v is None)
    assert unknown == [], f"not parameters of ArduCopter 4.7: {unknown}"
    assert got == pytest.approx(wanted)
    assert client.sysid == 3


def test_six_nodes_commit_upload_and_verify_from_the_vehicles_positions(copters, tmp_path) -> None:
    """Six ``parallax node`` processes, one per copter, plan from where the copters are;
    then one copter flies its mission and its node, restarted mid-flight, leaves the
    mission alone (:func:`restart_mid_flight`)."""
    path = SCENARIOS / "altitude-exp1.toml"

    def vehicle_of(uid: int) -> list[str]:
        return ["--vehicle", f"tcp:127.0.0.1:{port(uid)}", "--position", "vehicle"]

    t0 = time.monotonic()
    with NodeFormation(path, tmp_path, extra_for=vehicle_of) as form:
        ok = form.wait(lambda o: form.all_phase(("verified", "failed")), 300.0)
        took = time.monotonic() - t0
        assert ok, form.logs()
        assert form.all_phase(("verified",)), form.logs()
        plans = {uid: form.plan(uid) for uid in form.scenario.uav_ids}
        logs = {uid: p.log_path.read_text(encoding="utf-8") for uid, p in form.procs.items()}
        restart_mid_flight(form, RESTARTED)
    for uid, log in logs.items():  # each node spoke as its vehicle's companion computer
        assert f"system {uid} component 1 (ardupilot)" in log
        assert f"we speak as system {uid} component 191" in log
    print(f"\n6 nodes on 6 cold copters: all verified {took:.1f} s after start")
    assert len({json.dumps(p["uavs"]) for p in plans.values()}) == 1  # one plan
    for uid, plan in plans.items():
        slot = next(u for u in plan["uavs"] if u["id"] == uid)
        client = Client(f"tcp:127.0.0.1:{port(uid, serial=1)}")
        try:
            items = client.read_mission()
        finally:
            client.close()
        assert [i.command for i in items[1:]] == [
            M.MAV_CMD_NAV_TAKEOFF,
            M.MAV_CMD_NAV_WAYPOINT,
            M.MAV_CMD_NAV_LOITER_UNLIM,
        ]
        hold = items[-1]
        err_m = max(
            abs(hold.x / 1e7 - slot["lat_deg"]) * 111_320,
            abs(hold.y / 1e7 - slot["lon_deg"]) * 75_500,
        )
        assert err_m < 0.02, (uid, err_m)  # a quantum of 1e-7 degree
        assert canonical_frame(hold.frame) == M.MAV_FRAME_GLOBAL_RELATIVE_ALT
        assert hold.z == pytest.approx(slot["alt_m"] - 488.0, abs=0.2)  # home 488.0x m


RESTARTED = 2
"""The UAV whose node is restarted while its copter flies the formation's mission."""


def restart_mid_flight(form: NodeFormation, uid: int) -> None:
    """Copter ``uid`` flies the mission its node verified; the node is stopped (SIGTERM:
    status 0) and started again with the same command line while it climbs. The new node
    finds its stored plan, reads the mission back, uploads nothing, reports verified; the
    copter keeps flying the same mission (read back independently). It lands after."""
    from links.mavlink.vehicle import PymavlinkVehicle

    vehicle = PymavlinkVehicle.connect(f"tcp:127.0.0.1:{port(uid, serial=1)}")
    try:
        vehicle.start_mission(timeout_s=5.0)
    finally:
        vehicle.close()
    client = Client(f"tcp:127.0.0.1:{port(uid, serial=1)}")
    try:
        before = [(i.command, i.x, i.y, i.z) for i in client.read_mission()]
        climbing = client.climb_past(10.0, timeout_s=120.0)
        t0 = time.monotonic()
        assert form.restart(uid) == 0, form.logs()
        log_path = form.procs[uid].log_path
        end = time.monotonic() + 120.0
        while "leaving it alone" not in log_path.read_text() and time.monotonic() < end:
            assert form.procs[uid].popen.poll() is None, log_path.read_text()
            time.sleep(0.5)  # polls a log file a real process writes: no settling
        took = time.monotonic() - t0
        log = log_path.read_text()
        assert "leaving it alone" in log, log
        assert "uploaded and verified" not in log and "ERROR" not in log, log
        assert client.armed()
        assert client.climb_past(climbing + 5.0, timeout_s=120.0) > climbing  # still flying
        assert [(i.command, i.x, i.y, i.z) for i in client.read_mission()] == before
        print(f"\nnode {uid} restarted mid-flight: mission left alone {took:.1f} s after SIGTERM")
        ok = form.wait(  # the new process's status: verified, never joined an epoch
            lambda o: (
                o.statuses.get(uid, {}).get("verified") is True
                and o.statuses[uid].get("join_s") is None
            ),
            60.0,
        )
        client.land(timeout_s=180.0)
    finally:
        client.close()
    assert ok, "the restarted node's status never said verified"


def test_upload_formation_script_puts_a_mission_on_each_copter(copters, tmp_path) -> None:
    plan = tmp_path / "check.json"
    subprocess.run(
        [*PARALLAX, "check", str(SCENARIOS / "altitude-exp1.toml"), "--json", str(plan)],
        check=True,
        capture_output=True,
        timeout=120,
    )
    t0 = time.monotonic()
    r = subprocess.run(
        [str(ROOT / "sitl_configs" / "upload_formation.sh"), str(plan), "ardupilot"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        env={
            **os.environ,
            "PARALLAX_SITL_FIRST_INSTANCE": str(FIRST_ARDUPILOT),
            "PARALLAX": str(Path(sys.executable).parent / "parallax"),
        },
    )
    print(f"\nupload_formation.sh, 6 warm copters: {time.monotonic() - t0:.1f} s")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert r.stdout.count("items uploaded and read back identical") == 6
    assert r.stdout.rstrip().endswith("0 failure(s)")


def test_both_backends_upload_warm_and_an_independent_client_reads_it(
    copters, tmp_path, plan_uav
) -> None:
    plan = near_plan(
        tmp_path / "near.json", plan_uav, {4: (-200.0, 150.0, 40.0), 5: (120.0, -80.0, 50.0)}
    )
    times = {}
    for uid, backend, url in (
        (4, "pymavlink", f"tcp:127.0.0.1:{port(4)}"),
        (5, "mavsdk", f"tcpout://127.0.0.1:{port(5)}"),
    ):
        r = upload(
            "--vehicle",
            url,
            "--plan",
            str(plan),
            "--id",
            str(uid),
            "--backend",
            backend,
            "--heading",
            "target",
        )
        assert r.returncode == 0, r.stderr
        times[backend] = float(r.stdout.split("(upload and read-back ")[1].split(" s)")[0])
        client = Client(f"tcp:127.0.0.1:{port(uid, serial=1)}")
        try:
            items = client.read_mission()
        finally:
            client.close()
        assert [i.command for i in items[1:]] == [
            M.MAV_CMD_NAV_TAKEOFF,
            M.MAV_CMD_NAV_WAYPOINT,
            M.MAV_CMD_NAV_LOITER_UNLIM,
            M.MAV_CMD_CONDITION_YAW,
        ]
    print(f"\nupload + read-back, warm copter: {times}")
    assert all(t < 5.0 for t in times.values())


def test_a_copter_flies_to_its_slot_and_a_restarted_node_finds_its_mission(
    copters, tmp_path, plan_uav
) -> None:
    from links.mavlink.vehicle import PymavlinkVehicle
    from planner.plan.read import load_plan
    from planner.runtime.node.options import NodeOptions
    from planner.runtime.node.vehicle import VehicleAdapter
    from planner.scenario import load_scenario

    slots = {1: (150.0, 300.0, 60.0), 2: (-250.0, 120.0, 60.0)}
    plan_path = near_plan(tmp_path / "near.json", plan_uav, slots)
    r = upload(
        "--vehicle", f"tcp:127.0.0.1:{port(1)}", "--plan", str(plan_path), "--id", "1", "--start"
    )
    assert r.returncode == 0, r.stdout + r.stderr
    plan = load_plan(plan_path)
    slot = plan.uav(1)
    client = Client(f"tcp:127.0.0.1:{port(1, serial=1)}")
    try:
        t0 = time.monotonic()
        mean_h, max_h, mean_v = watch_hold(
            client,
            (slot.lat_deg, slot.lon_deg, slot.alt_m),
            within_m=3.0,
            hold_s=20.0,
            timeout_s=300.0,
        )
    finally:
        client.close()
    print(
        f"\ncopter at speed-up 5: holds its slot {time.monotonic() - t0:.0f} s after the start, "
        f"horizontal error mean {mean_h:.2f} m (max {max_h:.2f}), vertical {mean_v:+.2f} m"
    )
    assert mean_h < 3.0 and abs(mean_v) < 3.0
    # a node restarted mid-flight reads the mission back and finds it is the plan's
    opts = NodeOptions(node_id=1, vehicle=f"tcp:127.0.0.1:{port(1, serial=1)}")
    adapter = VehicleAdapter(
        lambda: PymavlinkVehicle.connect(opts.vehicle, heartbeat_timeout_s=10),
        opts,
        load_scenario(SCENARIOS / "altitude-exp1.toml"),
    )
    try:
        asyncio.run(adapter.connect())
        same = asyncio.run(adapter.check_mission(plan))
        adapter.me = 2  # UAV 2's slot is not what this vehicle flies
        other = asyncio.run(adapter.check_mission(plan))
    finally:
        asyncio.run(adapter.close())
    assert same.matches, same.differences
    assert not other.matches and any("item 1" in d for d in other.differences)


def test_killing_an_instance_ends_the_launcher_with_an_error(copters) -> None:
    victim = copters.pids[5]  # UAV 6
    os.kill(victim, signal.SIGKILL)
    status, out = copters.rest(60.0)
    assert status == 1, out
    assert "UAV 6 (instance 25" in out and "stopping the others" in out


@pytest.fixture
def plane(tmp_path):
    require("ardupilot", "arduplane")
    env = {"PARALLAX_SITL_FIRST_INSTANCE": str(PLANE_INSTANCE)}
    with launch("ardupilot/launch.sh", "plane", "1", "5", env=env, workdir=tmp_path) as launcher:
        launcher.read_until(r"all 1 instances listening", 120.0)
        yield launcher


def test_a_plane_loiters_around_its_slot(plane, tmp_path, plan_uav) -> None:
    wanted = read_parm_file(CONFIGS / "plane.parm")
    # SERIAL0 first: it starts the simulation
    client = Client(f"tcp:127.0.0.1:{port(1, first=PLANE_INSTANCE)}")
    try:
        got = {name: client.param(name) for name in wanted}
    finally:
        client.close()
    assert sorted(n for n, v in got.items() if v is None) == []
    assert got == pytest.approx(wanted)
    plan_path = near_plan(tmp_path / "near.json", plan_uav, {1: (600.0, 400.0, 120.0)})
    radius_m = 80.0
    client = Client(f"tcp:127.0.0.1:{port(1, serial=1, first=PLANE_INSTANCE)}")
    try:
        client.wait_prearm(120.0)  # a plane refuses to arm for a while after its fix
    finally:
        client.close()
    r = upload(
        "--vehicle",
        f"tcp:127.0.0.1:{port(1, first=PLANE_INSTANCE)}",
        "--plan",
        str(plan_path),
        "--id",
        "1",
        "--loiter-radius",
        str(radius_m),
        "--start",
    )
    assert r.returncode == 0, r.stdout + r.stderr
    slot = json.loads(plan_path.read_text())["uavs"][0]
    client = Client(f"tcp:127.0.0.1:{port(1, serial=1, first=PLANE_INSTANCE)}")
    try:
        mean_h, max_h, mean_v = watch_hold(
            client,
            (slot["lat_deg"], slot["lon_deg"], slot["alt_m"]),
            within_m=radius_m + 40.0,
            hold_s=100.0,
            timeout_s=400.0,
        )
    finally:
        client.close()
    print(
        f"\nplane at speed-up 5: loiters at mean {mean_h:.0f} m (max {max_h:.0f}) from its slot "
        f"for a {radius_m:.0f} m radius, {mean_v:+.1f} m vertically"
    )
    assert radius_m - 30.0 < mean_h < radius_m + 30.0
    assert abs(mean_v) < 15.0
