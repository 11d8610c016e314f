"""The mock vehicle in memory: the pymavlink backend and a mock autopilot joined by byte pipes.

No socket and no thread. Every message is a real MAVLink 2 frame, packed by one pymavlink
codec and parsed by the other, and the real client code runs
(:class:`~links.mavlink.vehicle.PymavlinkVehicle`: heartbeat, commands, position, home,
the mission protocol of :mod:`links.mavlink.protocol`). The mock runs in the caller's
thread whenever the client reads or waits, and every wait goes through an injected
:class:`Clock`: with a :class:`ManualClock` a wait advances virtual time in steps of
``step_s`` instead of sleeping, so timeouts, retries and the mock's re-requests happen in
the same order on every run and take no wall-clock time.

The constructor::

    MemoryVehicle(autopilot=None, *, clock=None, timeouts=DEFAULT_TIMEOUTS,
                  heartbeat_timeout_s=5.0, target_system=None, identity=COMPANION,
                  step_s=0.005)

``autopilot`` is a :class:`~links.mavlink.mock.autopilot.MockAutopilot`, or a
:class:`~links.mavlink.mock.config.MockConfig` (or None: the default one) for a fresh
autopilot started at ``clock()``; ``clock`` defaults to a new :class:`ManualClock`.
Like ``PymavlinkVehicle.connect`` it waits for the autopilot's heartbeat (raising
``MavlinkTimeoutError`` after ``heartbeat_timeout_s`` of clock time), so ``info`` holds
what the heartbeat said, and speaks as ``identity`` (by default the vehicle's companion
computer). A mock whose fault ends the link (``Faults.hang_up``) makes the next read
raise ``LinkClosedError``. In a test::

    clock = ManualClock()
    vehicle = MemoryVehicle(MockConfig(sysid=2, persona=Persona.ardupilot()), clock=clock)
    upload_and_verify(vehicle, items)          # real frames, virtual time
    vehicle.autopilot.user_items               # what the mock stored
    vehicle.close()                            # the autopilot keeps its mission:
    again = MemoryVehicle(vehicle.autopilot, clock=clock)

One vehicle at a time per autopilot. Calls may come from any thread (the node calls
through ``asyncio.to_thread``); they are serialised by a lock.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any, Protocol

from links.mavlink.autopilots import Autopilot
from links.mavlink.codec import Message, dialect
from links.mavlink.errors import LinkClosedError, MavlinkConnectionError
from links.mavlink.identity import COMPANION, Identity
from links.mavlink.link import VehicleInfo
from links.mavlink.mock.autopilot import MockAutopilot
from links.mavlink.mock.config import MockConfig
from links.mavlink.protocol import DEFAULT_TIMEOUTS, Timeouts
from links.mavlink.vehicle import PymavlinkVehicle

_M = dialect


class Clock(Protocol):
    """A monotonic clock in seconds that can also be waited on."""

    def __call__(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class ManualClock:
    """Virtual time: it moves only by :meth:`sleep` (or :meth:`advance`). Thread-safe.

    Args:
        start_s: the time it reads at first, seconds.
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = float(start_s)
        self._lock = threading.Lock()

    def __call__(self) -> float:
        with self._lock:
            return self._now_s

    def advance(self, seconds: float) -> None:
        """Move the time on by ``seconds`` (>= 0)."""
        if seconds < 0:
            raise ValueError(f"a clock does not go back ({seconds} s)")
        with self._lock:
            self._now_s += seconds

    def sleep(self, seconds: float) -> None:
        """Waiting ``seconds`` is advancing by them."""
        self.advance(seconds)


class SystemClock:
    """Wall-clock time: ``time.monotonic`` and ``time.sleep``."""

    def __call__(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        time.sleep(seconds)


class _Pipe:
    """Bytes written at one end, taken at the other; a ``file`` for pymavlink's codec."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._lock = threading.Lock()

    def write(self, data: bytes) -> None:
        with self._lock:
            self._buf += data

    def take(self) -> bytes:
        with self._lock:
            data = bytes(self._buf)
            self._buf.clear()
        return data


class MemoryConnection:
    """The GCS end of an in-memory link, with what the pymavlink backend uses of a
    pymavlink connection: ``mav``, ``recv_msg``, ``select``, ``messages``, ``close``.

    Args:
        autopilot: the mock at the other end.
        clock: whose time the mock sees and through which :meth:`select` waits.
        source_system, source_component: the GCS's own ids.
        step_s: the longest single wait; the mock runs after each.

    Attributes:
        frames_to_vehicle, frames_to_gcs: MAVLink frames carried each way.
    """

    def __init__(
        self,
        autopilot: MockAutopilot,
        clock: Clock,
        *,
        source_system: int = 255,
        source_component: int = _M.MAV_COMP_ID_MISSIONPLANNER,
        step_s: float = 0.005,
    ) -> None:
        if step_s <= 0:
            raise ValueError(f"step_s must be positive, got {step_s}")
        self.autopilot = autopilot
        self.clock = clock
        self.step_s = step_s
        self._to_vehicle, self._to_gcs = _Pipe(), _Pipe()
        self.mav = dialect.MAVLink(
            self._to_vehicle, srcSystem=source_system, srcComponent=source_component
        )
        self._vehicle_mav = dialect.MAVLink(
            self._to_gcs,
            srcSystem=autopilot.config.sysid,
            srcComponent=_M.MAV_COMP_ID_AUTOPILOT1,
        )
        self._received: deque[Message] = deque()
        self.messages: dict[str, Message] = {}
        self.frames_to_vehicle = self.frames_to_gcs = 0
        self._lock = threading.RLock()
        self._closed = False

    def pump(self) -> None:
        """Hand the mock what the GCS wrote, let it run at ``clock()``, and parse what
        it sent back."""
        with self._lock:
            if self._closed:
                raise MavlinkConnectionError("the in-memory link is closed")
            now = self.clock()
            for msg in _parse(self._vehicle_mav, self._to_vehicle.take()):
                self.frames_to_vehicle += 1
                self.autopilot.handle(msg, now)
            if self.autopilot.hang_up is not None:
                self._closed = True
                how = "closed" if self.autopilot.hang_up == "eof" else "reset"
                raise LinkClosedError(f"the vehicle {how} the in-memory link")
            for msg in self.autopilot.tick(now):
                self._vehicle_mav.send(msg)
            for msg in _parse(self.mav, self._to_gcs.take()):
                self.frames_to_gcs += 1
                self._received.append(msg)

    def recv_msg(self) -> Message | None:
        """The next message from the mock, or None (never waits)."""
        with self._lock:
            self.pump()
            if not self._received:
                return None
            msg = self._received.popleft()
            self.messages[msg.get_type()] = msg
            return msg

    def select(self, timeout_s: float) -> bool:
        """Wait (on the clock) until a message from the mock is there, at most
        ``timeout_s``; True if one is."""
        with self._lock:
            end = self.clock() + timeout_s
            self.pump()
            while not self._received:
                left = end - self.clock()
                if left <= 0:
                    return False
                self.clock.sleep(min(self.step_s, left))
                self.pump()
            return True

    def close(self) -> None:
        """Close this end (the autopilot stays as it is). Idempotent."""
        with self._lock:
            self._closed = True


def _parse(mav: Any, data: bytes) -> list[Message]:
    return (mav.parse_buffer(data) or []) if data else []


class MemoryVehicle(PymavlinkVehicle):
    """The pymavlink backend connected in memory to a mock autopilot (see the module
    docstring for the constructor).

    Attributes:
        autopilot: the mock at the other end (read its state between calls).
        clock: the clock the link and the mock run on.
        connection: the in-memory connection (frame counters).
    """

    def __init__(
        self,
        autopilot: MockAutopilot | MockConfig | None = None,
        *,
        clock: Clock | None = None,
        timeouts: Timeouts = DEFAULT_TIMEOUTS,
        heartbeat_timeout_s: float = 5.0,
        target_system: int | None = None,
        identity: Identity = COMPANION,
        step_s: float = 0.005,
    ) -> None:
        self.clock: Clock = clock if clock is not None else ManualClock()
        if not isinstance(autopilot, MockAutopilot):
            autopilot = MockAutopilot(autopilot or MockConfig(), now=self.clock())
        self.autopilot = autopilot
        self.connection = MemoryConnection(
            autopilot,
            self.clock,
            source_system=identity.system_for(target_system),
            source_component=identity.component_id,
            step_s=step_s,
        )
        super().__init__(
            self.connection,
            VehicleInfo(0, 0, Autopilot.GENERIC),
            timeouts,
            self.clock,
            identity=identity,
        )
        self._identify(target_system, heartbeat_timeout_s, None)
