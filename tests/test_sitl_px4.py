"""Real PX4 1.17 SITL (SIH quadcopter; ``../shared/sitl/px4`` or ``$PARALLAX_SITL_DIR``).

``sitl_configs/px4/launch.sh 1`` (instance 8, speed-up 10) starts PX4 with
MAV_SYS_ID = the UAV id and mission.params applied, every name read back over MAVLink;
both backends upload (read back independently on PX4's GCS port); the quad flies its
mission (AMSL altitudes: PX4 resets home when it arms) until it holds its slot; a
restarted node's check finds the flying mission matches; SIGTERM to the launcher stops
the px4 process itself. Figures are printed (``-s``) and recorded in docs/sitl.md.
"""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from nodeharness import SCENARIOS
from sitl import PX4_INSTANCE, ROOT, Client, alive, launch, read_parm_file, require, watch_hold

from links.mavlink.codec import dialect

pytestmark = pytest.mark.slow
M = dialect
PARALLAX = [sys.executable, "-m", "planner.cli"]
API = f"udpin:127.0.0.1:{14540 + PX4_INSTANCE}"
GCS = f"udpout:127.0.0.1:{18570 + PX4_INSTANCE}"
ORIGIN = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}


@pytest.fixture(scope="module")
def px4(tmp_path_factory):
    require("px4", "bin", "px4")
    work = tmp_path_factory.mktemp("px4")
    env = {"PARALLAX_SITL_FIRST_INSTANCE": str(PX4_INSTANCE), "PX4_SIM_SPEED_FACTOR": "10"}
    with launch("px4/launch.sh", "1", env=env, workdir=work) as launcher:
        launcher.read_until(r"all 1 instances up", 120.0)
        yield launcher


@pytest.fixture(scope="module")
def gcs(px4):
    """An independent pymavlink client on PX4's GCS link."""
    client = Client(GCS, 60.0)
    try:
        yield client
    finally:
        client.close()


def near_plan(path: Path, plan_uav) -> Path:
    doc = {
        "origin": dict(ORIGIN),
        "target_enu_m": [300.0, 300.0, 0.0],
        "uavs": [plan_uav(1, (120.0, 200.0, 40.0), 0), plan_uav(2, (-150.0, 90.0, 40.0), 0)],
    }
    path.write_text(json.dumps(doc))
    return path


def upload(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*PARALLAX, "upload", "--vehicle", *args],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )


def test_the_launcher_sets_the_id_and_every_parameter(px4, gcs) -> None:
    assert px4.lines[0].startswith(f"UAV 1: MAV_SYS_ID 1, instance {PX4_INSTANCE}")
    assert gcs.sysid == 1  # the UAV id, not PX4's instance + 1
    wanted = read_parm_file(ROOT / "sitl_configs" / "px4" / "mission.params")
    got = {name: gcs.param(name) for name in wanted}
    assert sorted(n for n, v in got.items() if v is None) == []
    assert got == pytest.approx(wanted)


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_both_backends_upload_and_an_independent_client_reads_it(
    px4, gcs, tmp_path, plan_uav, backend
) -> None:
    plan = near_plan(tmp_path / "near.json", plan_uav)
    url = API if backend == "pymavlink" else API.replace("udpin:", "udpin://")
    r = upload(url, "--plan", str(plan), "--id", "2", "--backend", backend, "--heading", "target")
    assert r.returncode == 0, r.stdout + r.stderr
    took = float(r.stdout.split("(upload and read-back ")[1].split(" s)")[0])
    print(f"\nPX4 upload + read-back ({backend}): {took:.2f} s")
    items = gcs.read_mission()
    slot = json.loads(plan.read_text())["uavs"][1]
    assert [i.command for i in items] == [
        M.MAV_CMD_NAV_TAKEOFF,
        M.MAV_CMD_NAV_WAYPOINT,
        M.MAV_CMD_NAV_LOITER_UNLIM,
    ]
    assert {i.frame for i in items} == {M.MAV_FRAME_GLOBAL_INT}  # AMSL for PX4
    assert items[2].z == pytest.approx(slot["alt_m"], abs=1e-3)
    assert (items[2].x, items[2].y) == (round(slot["lat_deg"] * 1e7), round(slot["lon_deg"] * 1e7))
    assert 0.0 <= items[2].param4 < 360.0  # faces the target: PX4 flies param4
    assert took < 5.0


def test_the_quad_flies_to_its_slot_and_a_restarted_node_finds_its_mission(
    px4, gcs, tmp_path, plan_uav
) -> None:
    from links.mavlink.vehicle import PymavlinkVehicle
    from planner.plan.read import load_plan
    from planner.runtime.node.options import NodeOptions
    from planner.runtime.node.vehicle import VehicleAdapter
    from planner.scenario import load_scenario

    plan_path = near_plan(tmp_path / "near.json", plan_uav)
    r = upload(API, "--plan", str(plan_path), "--id", "1", "--start")
    assert r.returncode == 0, r.stdout + r.stderr
    slot = load_plan(plan_path).uav(1)
    t0 = time.monotonic()
    mean_h, max_h, mean_v = watch_hold(
        gcs, (slot.lat_deg, slot.lon_deg, slot.alt_m), within_m=3.0, hold_s=30.0, timeout_s=300.0
    )
    print(
        f"\nPX4 at speed-up 10: holds its slot {time.monotonic() - t0:.0f} s after the start, "
        f"horizontal error mean {mean_h:.2f} m (max {max_h:.2f}), vertical {mean_v:+.2f} m"
    )
    assert mean_h < 3.0 and abs(mean_v) < 2.0
    opts = NodeOptions(node_id=1, vehicle=API)
    adapter = VehicleAdapter(
        lambda: PymavlinkVehicle.connect(API, heartbeat_timeout_s=10),
        opts,
        load_scenario(SCENARIOS / "altitude-exp1.toml"),
    )
    try:
        asyncio.run(adapter.connect())
        check = asyncio.run(adapter.check_mission(load_plan(plan_path)))
    finally:
        asyncio.run(adapter.close())
    assert check.matches, check.differences


def test_sigterm_stops_the_px4_process_itself(px4) -> None:
    pid = px4.pids[0]
    assert alive(pid)
    px4.proc.send_signal(signal.SIGTERM)
    status, out = px4.rest(60.0)
    assert status == 0 and "stopped 1 px4 instances" in out
    end = time.monotonic() + 30.0
    while alive(pid) and time.monotonic() < end:
        time.sleep(0.1)
    assert not alive(pid)
