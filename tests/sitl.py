"""Real autopilots for tests: find the SITL binaries, run ``sitl_configs``' launchers,
read missions and parameters back independently, watch a flight.

The binaries are looked for in ``$PARALLAX_SITL_DIR`` or ``../shared/sitl`` from the
project root (or from the main checkout of a git worktree); a test that needs them
skips, saying where it looked, when they are absent. Launchers run in their own process
group and are stopped by it; instances use numbers of their own
(:data:`FIRST_ARDUPILOT`, :data:`PLANE_INSTANCE`, :data:`PX4_INSTANCE`), away from a
user's 0… and below 40 (kept for other tests).

Every wait is on a condition (a launcher's line, a MAVLink message) with a generous
bound that only guards against a hang.
"""

from __future__ import annotations

import math
import os
import re
import select
import signal
import struct
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pymap3d
import pytest

from links.mavlink.codec import dialect, mavutil

M = dialect
ROOT = Path(__file__).resolve().parents[1]
FIRST_ARDUPILOT = 20
"""Instance of the first ArduPilot UAV (TCP 5960): clear of a user's instances 0…"""
PLANE_INSTANCE = 27
"""Instance of the tests' ArduPlane (TCP 6030), apart from the copters 20…25."""
PX4_INSTANCE = 8
"""PX4 instance of the tests (PX4 shares one API port above instance 9)."""


def sitl_dir() -> Path:
    """``$PARALLAX_SITL_DIR``, else ``../shared/sitl`` beside the project, else (in a git
    worktree, whose ``.git`` is a file naming the main checkout's) beside the main
    checkout."""
    env = os.environ.get("PARALLAX_SITL_DIR")
    if env:
        return Path(env)
    beside = ROOT.parent / "shared" / "sitl"
    dotgit = ROOT / ".git"
    if beside.exists() or not dotgit.is_file():
        return beside
    text = dotgit.read_text(encoding="utf-8", errors="replace").strip()
    if not text.startswith("gitdir:"):
        return beside
    gitdir = Path(text.removeprefix("gitdir:").strip())  # MAIN/.git/worktrees/NAME
    main_shared = gitdir.parents[2].parent / "shared" / "sitl"
    return main_shared if main_shared.exists() else beside


def require(*parts: str) -> Path:
    """The SITL file ``parts`` (e.g. ``"ardupilot", "arducopter"``), or skip saying why."""
    path = sitl_dir().joinpath(*parts)
    if not path.exists():
        pytest.skip(f"no SITL at {path} (set PARALLAX_SITL_DIR to a folder like ../shared/sitl)")
    return path


@dataclass
class Launcher:
    """A ``sitl_configs/*/launch.sh`` run: its process and the lines it printed."""

    proc: subprocess.Popen
    lines: list[str] = field(default_factory=list)
    pids: list[int] = field(default_factory=list)
    _pending: str = ""

    def read_until(self, pattern: str, timeout_s: float) -> str:
        """The first output line matching ``pattern``; fails if the launcher ends first.

        Reads the pipe's descriptor itself (a buffered reader would hold lines that
        ``select`` no longer reports)."""
        end = time.monotonic() + timeout_s
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        while time.monotonic() < end:
            while "\n" in self._pending:
                line, self._pending = self._pending.split("\n", 1)
                self.lines.append(line)
                if found := re.search(r"pid (\d+)", line):
                    self.pids.append(int(found.group(1)))
                if re.search(pattern, line):
                    return line
            ready, _, _ = select.select([fd], [], [], 1.0)
            if not ready:
                continue
            data = os.read(fd, 65536)
            if not data:
                raise AssertionError(f"launcher ended: {self.lines} {self._pending!r}")
            self._pending += data.decode(errors="replace")
        raise AssertionError(f"no line {pattern!r} in {timeout_s} s: {self.lines}")

    def rest(self, timeout_s: float) -> tuple[int, str]:
        """Wait for the launcher to end; (status, the rest of its output)."""
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            ready, _, _ = select.select([fd], [], [], 1.0)
            if ready:
                data = os.read(fd, 65536)
                if not data:
                    break
                self._pending += data.decode(errors="replace")
        self.proc.wait(max(1.0, end - time.monotonic()))
        return self.proc.returncode, self._pending


@contextmanager
def launch(script: str, *args: str, env: dict[str, str], workdir: Path) -> Iterator[Launcher]:
    """Run ``sitl_configs/<script>`` with ``args``; stopped (SIGTERM to its group, then
    SIGKILL to its instances) when the block ends, however it ends."""
    proc = subprocess.Popen(
        [str(ROOT / "sitl_configs" / script), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={
            **os.environ,
            "PARALLAX_SITL_DIR": str(sitl_dir()),
            "PARALLAX_SITL_WORKDIR": str(workdir),
            **env,
        },
        start_new_session=True,
    )
    launcher = Launcher(proc)
    try:
        yield launcher
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
        for pid in launcher.pids:  # instances must not outlive the test
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
        if proc.stdout is not None:
            proc.stdout.close()


def alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie counts as ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


# -- an independent MAVLink client (pymavlink alone, none of links.mavlink's code) -------


class Client:
    """A plain pymavlink connection as a second ground station (system 250)."""

    def __init__(self, url: str, timeout_s: float = 30.0) -> None:
        self.conn = mavutil.mavlink_connection(url, source_system=250, source_component=190)
        end, hb = time.monotonic() + timeout_s, None
        while hb is None and time.monotonic() < end:
            self.heartbeat()  # over udpout the vehicle learns our address from it
            hb = self.conn.recv_match(
                type="HEARTBEAT",
                blocking=True,
                timeout=0.5,
                condition="HEARTBEAT.autopilot != 8",  # not a GCS's
            )
        assert hb is not None, f"no heartbeat on {url}"
        self.sysid, self.compid = hb.get_srcSystem(), hb.get_srcComponent()

    def close(self) -> None:
        self.conn.close()

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def _from_vehicle(self, kind: str, timeout_s: float):
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            m = self.conn.recv_match(type=kind, blocking=True, timeout=min(left, 0.5))
            if m is not None and m.get_srcSystem() == self.sysid:
                return m
            self.heartbeat()
        return None

    def read_mission(self, timeout_s: float = 20.0) -> list:
        """The mission as MISSION_ITEM_INT messages, by the protocol, by hand."""
        c = self.conn
        for _ in range(10):
            c.mav.mission_request_list_send(self.sysid, self.compid, M.MAV_MISSION_TYPE_MISSION)
            count = self._from_vehicle("MISSION_COUNT", 1.5)
            if count is not None:
                break
        assert count is not None, "no MISSION_COUNT"
        items = []
        for seq in range(count.count):
            for _ in range(10):
                c.mav.mission_request_int_send(
                    self.sysid, self.compid, seq, M.MAV_MISSION_TYPE_MISSION
                )
                item = self._from_vehicle("MISSION_ITEM_INT", 1.0)
                if item is not None and item.seq == seq:
                    items.append(item)
                    break
            else:
                raise AssertionError(f"item {seq} never came")
        c.mav.mission_ack_send(self.sysid, self.compid, M.MAV_MISSION_ACCEPTED, 0)
        return items

    def param(self, name: str, timeout_s: float = 10.0) -> float | None:
        """The value of parameter ``name`` (ints decoded as PX4 sends them), None if the
        vehicle does not answer for it (asked again every half second: under the whole
        suite's load a request or its answer over PX4's UDP link went missing for 3 s)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.conn.mav.param_request_read_send(self.sysid, self.compid, name.encode(), -1)
            m = self._from_vehicle("PARAM_VALUE", 0.5)
            if m is not None and m.param_id == name:
                if m.param_type in (M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_UINT8) and (
                    abs(m.param_value) < 1e-30 and m.param_value != 0
                ):  # PX4 sends integers as their bits in the float
                    return float(struct.unpack("<i", struct.pack("<f", m.param_value))[0])
                return float(m.param_value)
        return None

    def wait_prearm(self, timeout_s: float) -> None:
        """Wait until SYS_STATUS says the pre-arm checks pass (ArduPilot's
        ``MAV_SYS_STATUS_PREARM_CHECK`` health bit)."""
        bit = M.MAV_SYS_STATUS_PREARM_CHECK
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = self._from_vehicle("SYS_STATUS", 2.0)
            if (
                m is not None
                and m.onboard_control_sensors_present & m.onboard_control_sensors_health & bit
            ):
                return
        raise AssertionError(f"pre-arm checks still failing after {timeout_s} s")

    def armed(self, timeout_s: float = 5.0) -> bool:
        """Whether the vehicle's next heartbeat says it is armed."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            hb = self._from_vehicle("HEARTBEAT", 1.0)
            if hb is not None and hb.autopilot != M.MAV_AUTOPILOT_INVALID:
                return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        raise AssertionError("no heartbeat from the vehicle")

    def land(self, timeout_s: float) -> None:
        """Command a landing (MAV_CMD_NAV_LAND here) and wait until the vehicle has
        disarmed on the ground."""
        self.conn.mav.command_long_send(
            self.sysid, self.compid, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, math.nan, 0, 0, 0
        )
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if not self.armed():
                return
        raise AssertionError(f"still armed {timeout_s} s after the landing command")

    def climb_past(self, height_m: float, timeout_s: float) -> float:
        """Wait until the vehicle is ``height_m`` above home; its height then, metres."""
        self.ask(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5.0)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            msg = self.position(2.0)
            if msg is not None and msg.relative_alt / 1000.0 > height_m:
                return msg.relative_alt / 1000.0
        raise AssertionError(f"not {height_m} m above home after {timeout_s} s")

    def position(self, timeout_s: float = 5.0):
        return self._from_vehicle("GLOBAL_POSITION_INT", timeout_s)

    def ask(self, msg_id: int, rate_hz: float) -> None:
        self.conn.mav.command_long_send(
            self.sysid,
            self.compid,
            M.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            msg_id,
            1e6 / rate_hz,
            0,
            0,
            0,
            0,
            0,
        )


def read_parm_file(path: Path) -> dict[str, float]:
    """NAME VALUE lines of an ArduPilot .parm or PX4 params file."""
    out = {}
    for raw in path.read_text().splitlines():
        line = raw.split("#", 1)[0].strip()
        if line:
            name, value = line.split()[:2]
            out[name] = float(value)
    return out


def slot_error_m(msg, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> tuple[float, float]:
    """(horizontal, vertical) distance of a GLOBAL_POSITION_INT from a point, metres."""
    e, n, u = pymap3d.geodetic2enu(
        msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0, lat_deg, lon_deg, alt_amsl_m
    )
    return math.hypot(float(e), float(n)), float(u)


def watch_hold(
    client: Client,
    slot: tuple[float, float, float],
    *,
    within_m: float,
    hold_s: float,
    timeout_s: float,
) -> tuple[float, float, float]:
    """Wait until the vehicle has stayed within ``within_m`` horizontally of ``slot`` for
    ``hold_s`` seconds of its own time (``GLOBAL_POSITION_INT.time_boot_ms``: simulated
    seconds, whatever the speed-up), then measure for another ``hold_s``; return (mean
    horizontal, max horizontal, mean vertical) error over that measurement, metres.
    ``timeout_s`` (wall) only guards against a hang."""
    client.ask(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10.0)
    end = time.monotonic() + timeout_s
    since_s: float | None = None
    measured: list[tuple[float, float]] = []
    while time.monotonic() < end:
        msg = client.position(2.0)
        if msg is None:
            continue
        h, v = slot_error_m(msg, *slot)
        now_s = msg.time_boot_ms / 1000.0
        if h > within_m:
            since_s, measured = None, []
            continue
        since_s = now_s if since_s is None else since_s
        if now_s - since_s >= hold_s:
            measured.append((h, v))
        if now_s - since_s >= 2 * hold_s:
            hs = [x[0] for x in measured]
            return sum(hs) / len(hs), max(hs), sum(x[1] for x in measured) / len(measured)
    raise AssertionError(f"the vehicle did not hold within {within_m} m of {slot}")
