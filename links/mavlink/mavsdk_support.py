"""What the MAVSDK backend needs around MAVSDK itself: its import and log routing, the
vehicle's own MISSION_ACK, and its results as our errors.

MAVSDK folds several ``MAV_MISSION_RESULT`` codes into one result (measured with mavsdk
4.1 against the mock: ``MAV_MISSION_UNSUPPORTED_FRAME`` and ``MAV_MISSION_UNSUPPORTED``
both become ``UNSUPPORTED``; ``MAV_MISSION_INVALID`` and ``MAV_MISSION_INVALID_PARAM1``…
``PARAM7`` become ``INVALID_ARGUMENT``; ``MAV_MISSION_ERROR`` becomes ``PROTOCOL_ERROR``).
:class:`DirectFeed` therefore listens (``mavlink_direct``) for the ``MISSION_ACK`` the
vehicle sent, and :func:`mission_error` names that code exactly; only if none was seen
does it fall back to the code MAVSDK's result stands for, saying it is MAVSDK's. The same
feed carries the messages that tell whether a position is fit to use
(:mod:`links.mavlink.readiness`), so both backends decide that by one rule.
"""

from __future__ import annotations

import contextlib
import json
import logging
import threading
import time
from collections.abc import Sequence
from typing import Any

from links.mavlink.codec import dialect, enum_name
from links.mavlink.errors import BackendError, MavlinkTimeoutError, MissionNackError

_M = dialect

_RESULT_TO_MAV: dict[str, int] = {
    "TOO_MANY_MISSION_ITEMS": _M.MAV_MISSION_NO_SPACE,
    "DENIED": _M.MAV_MISSION_DENIED,
    "INVALID_SEQUENCE": _M.MAV_MISSION_INVALID_SEQUENCE,
    "TRANSFER_CANCELLED": _M.MAV_MISSION_OPERATION_CANCELLED,
}
"""MAVSDK results that stand for exactly one ``MAV_MISSION_RESULT``."""
_FOLDED = {
    "UNSUPPORTED": "MAV_MISSION_UNSUPPORTED or MAV_MISSION_UNSUPPORTED_FRAME",
    "INVALID_ARGUMENT": "MAV_MISSION_INVALID or MAV_MISSION_INVALID_PARAMn",
    "PROTOCOL_ERROR": "MAV_MISSION_ERROR, or a broken transfer",
}
"""MAVSDK results that stand for several (named when the vehicle's ACK was not seen)."""

_log = logging.getLogger("links.mavlink.mavsdk")
_logs_routed: list[bool] = []


def _route_logs() -> None:
    """Send MAVSDK's C++ log lines to Python logging instead of stdout (once)."""
    if _logs_routed:
        return
    from mavsdk.logging import log_subscribe

    def on_log(level: Any, message: str, _file: str | None, _line: int) -> bool:
        _log.debug("%s %s", getattr(level, "name", level), message)
        return True

    log_subscribe(on_log)
    _logs_routed.append(True)


def import_mavsdk() -> Any:
    """``mavsdk.asyncio``, with MAVSDK's logs routed to Python logging."""
    try:
        import mavsdk.asyncio as sdk
    except ImportError as exc:  # pragma: no cover - mavsdk is a dependency
        raise BackendError(f"the mavsdk package (4.x) is not available: {exc}") from exc
    _route_logs()
    return sdk


class Fields:
    """A message MAVSDK passed on (``mavlink_direct``): its name and fields, read like a
    pymavlink message (``get_type()``, attributes), so :class:`Readiness` takes it."""

    def __init__(self, name: str, fields: dict[str, Any]) -> None:
        self._name = name
        self.__dict__.update(fields)

    def get_type(self) -> str:
        return self._name


class DirectFeed:
    """Messages of the given names from the vehicle, as MAVSDK received them.

    The subscription callbacks run on MAVSDK's thread and only append to a list.

    Args:
        system: the MAVSDK system; ``vehicle_system_id`` its system id.
        names: message names (``"MISSION_ACK"``, ``"GPS_RAW_INT"`` …).
    """

    def __init__(self, system: Any, vehicle_system_id: int, names: Sequence[str]) -> None:
        from mavsdk.plugins.mavlink_direct import MavlinkDirect

        self._vehicle = vehicle_system_id
        self._got: list[Fields] = []
        self._lock = threading.Lock()
        self._plugin: Any = MavlinkDirect(system._system)
        self._handles = [self._plugin.subscribe_message(n, self._on_message) for n in names]

    def _on_message(self, message: Any, _user_data: Any = None) -> None:  # MAVSDK's thread
        if getattr(message, "system_id", None) != self._vehicle:
            return
        try:
            fields = json.loads(message.fields_json)
        except (ValueError, TypeError):
            return
        if isinstance(fields, dict):
            with self._lock:
                self._got.append(Fields(message.message_name, fields))

    def drain(self) -> list[Fields]:
        """The messages received since the last call, oldest first."""
        with self._lock:
            got, self._got = self._got, []
        return got

    def last_nack(self, wait_s: float = 0.5) -> int | None:
        """The last failing ``MISSION_ACK`` code received since the last drain, waiting up
        to ``wait_s`` for it (MAVSDK may report the failure before it passes the message
        on), or None."""
        end = time.monotonic() + wait_s
        while True:
            codes = [int(m.type) for m in self.drain() if m.get_type() == "MISSION_ACK"]
            failing = [c for c in codes if c != _M.MAV_MISSION_ACCEPTED]
            if failing:
                return failing[-1]
            if time.monotonic() >= end:
                return None
            time.sleep(0.01)

    def command(self, target_component: int, command: int, *params: float) -> None:
        """Send a COMMAND_LONG to the vehicle (not waiting for its ACK)."""
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        fields = {"target_system": self._vehicle, "target_component": target_component}
        fields |= {"command": command, "confirmation": 0}
        fields |= {f"param{i + 1}": v for i, v in enumerate(p)}
        msg = MavlinkMessage("COMMAND_LONG", 0, 0, self._vehicle, target_component,
                             json.dumps(fields))  # fmt: skip
        with contextlib.suppress(Exception):  # best effort, as the pymavlink backend's
            self._plugin.send_message(msg)

    def destroy(self) -> None:
        if self._plugin is not None:
            for handle in self._handles:
                self._plugin.unsubscribe_message(handle)
            self._plugin.destroy()
            self._plugin = None


def mission_error(
    exc: Any, operation: str, elapsed_s: float, vehicle_code: int | None
) -> Exception:
    """Our error for MAVSDK's failed mission ``operation`` (``exc``: its MissionRawError)."""
    name = getattr(getattr(exc, "result", None), "name", "UNKNOWN")
    if vehicle_code is not None:
        return MissionNackError(
            vehicle_code, f"{enum_name('MAV_MISSION_RESULT', vehicle_code)}", operation
        )
    if name == "TIMEOUT":
        return MavlinkTimeoutError(
            f"the vehicle to answer during the mission {operation}",
            elapsed_s,
            "MAVSDK gave up (TIMEOUT); the link may be down",
        )
    if name in _RESULT_TO_MAV:
        value = _RESULT_TO_MAV[name]
        return MissionNackError(value, f"{enum_name('MAV_MISSION_RESULT', value)}", operation)
    if name in _FOLDED:
        return BackendError(
            f"mission {operation} refused: MAVSDK {name} ({_FOLDED[name]}; the vehicle's "
            "MISSION_ACK was not seen)"
        )
    return BackendError(f"MAVSDK mission {operation} failed: {name}")
