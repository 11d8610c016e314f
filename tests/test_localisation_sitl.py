"""The closed loop once with real ArduPilot SITL copters (slow; skips, saying why, where
../shared/sitl has none): six copters (instances 40…45), six ``parallax node`` processes
planning from the vehicles' own positions and starting their missions, ``parallax
emitter`` publishing bearings from the positions the nodes read over MAVLink; the
estimate converges on the hidden emitter and the formation re-plans around it."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
from nodeharness import NodeFormation
from sitl import launch, require
from test_localisation_swarm import _six

pytestmark = pytest.mark.slow
FIRST = 40
"""ArduPilot instances 40…45 (TCP 6160…): clear of every other test's."""
TRUTH = (600.0, 450.0, 0.0)


def _port(uav: int) -> int:
    return 5760 + 10 * (FIRST + uav - 1)


def test_closed_loop_on_ardupilot_copters(tmp_path):
    require("ardupilot", "arducopter")
    scenario = _six(tmp_path)
    text = scenario.read_text().replace(
        "emitter_enu_m = [1600.0, 1200.0, 0.0]", f"emitter_enu_m = {list(TRUTH)}"
    )
    scenario.write_text(text)
    env = {"PARALLAX_SITL_FIRST_INSTANCE": str(FIRST)}
    work = tmp_path / "sitl"
    work.mkdir()
    with launch("ardupilot/launch.sh", "copter", "6", "5", env=env, workdir=work) as launcher:
        launcher.read_until(r"all 6 instances listening", 120.0)

        def vehicle_of(uid: int) -> list[str]:
            return [
                "--vehicle",
                f"tcp:127.0.0.1:{_port(uid)}",
                "--position",
                "vehicle",
                "--start-missions",
            ]

        with NodeFormation(scenario, tmp_path / "nodes", extra_for=vehicle_of) as form:
            assert form.wait(lambda o: form.all_phase(("verified", "failed")), 300.0), form.logs()
            assert form.all_phase(("verified",)), form.logs()
            emitter = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "planner.cli",
                    "emitter",
                    "--scenario",
                    str(scenario),
                    "--connect",
                    form.seed_ep,
                    "--emitter",
                    ",".join(map(str, TRUTH)),
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            try:
                errors: list[float] = []

                def converged(o) -> bool:
                    em = (o.statuses.get(1) or {}).get("emitter") or {}
                    if em.get("enu_m") is None:
                        return False
                    errors.append(float(np.linalg.norm(np.array(em["enu_m"]) - TRUTH)))
                    replanned = all(
                        (o.statuses.get(i) or {}).get("replans", 0) >= 1 for i in range(1, 7)
                    )
                    return replanned and errors[-1] < 3 * em["sqrt_trace_m"]

                t0 = time.monotonic()
                ok = form.wait(converged, 400.0)
                took = time.monotonic() - t0
            finally:
                emitter.terminate()
                emitter.wait(10)
            assert ok, (errors[-5:], form.logs())
            # the copters fly their missions: climbing toward their layers (read over MAVLink)
            heights = [
                (form.observer.statuses[i].get("position_enu_m") or [0, 0, 0])[2]
                for i in range(1, 7)
            ]
            assert min(heights) > 10.0, heights
            assert errors[0] > errors[-1]
            plans = [form.plan(i) for i in range(1, 7)]
            assert len({str(p["x"]) for p in plans}) == 1 and plans[0]["epoch"] >= 1
            print(
                f"\nclosed loop on 6 ArduPilot copters: re-planned and within 3 sqrt(trace) "
                f"{took:.0f} s after the emitter started; error {errors[0]:.1f} -> "
                f"{errors[-1]:.2f} m"
            )
