"""``COMMAND_LONG`` handling of the mock: stream rates, message requests, arming, modes,
mission start.

:class:`Commands` answers one command with its ``MAV_RESULT`` and the messages that
follow the ``COMMAND_ACK`` (a requested message); it changes the :class:`Modes`, the
:class:`~links.mavlink.mock.telemetry.StreamRates` and the mission's current item it
was given. Anything it does not know is ``MAV_RESULT_UNSUPPORTED``.

Custom modes meaning "fly the mission": ArduCopter AUTO (``COPTER_MODE_AUTO``, 3); PX4
main mode AUTO (4) with sub mode MISSION (4), packed as ``main << 16 | sub << 24`` (the
dialect has no PX4 enums).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from links.mavlink.autopilots import Autopilot
from links.mavlink.codec import Message, dialect
from links.mavlink.mock.missions import MissionServer
from links.mavlink.mock.telemetry import StreamRates

_M = dialect

ARDUPILOT_AUTO = _M.COPTER_MODE_AUTO
_PX4_MAIN_MODE_AUTO, _PX4_AUTO_SUB_MODE_MISSION = 4, 4
PX4_AUTO_MISSION = (_PX4_MAIN_MODE_AUTO << 16) | (_PX4_AUTO_SUB_MODE_MISSION << 24)

Reply = tuple[int, list[Message]]
"""A command's ``MAV_RESULT`` and the messages sent after its ``COMMAND_ACK``."""


def auto_mission_mode(autopilot: Autopilot) -> int:
    """The custom mode in which ``autopilot`` flies its mission."""
    return ARDUPILOT_AUTO if autopilot is Autopilot.ARDUPILOT else PX4_AUTO_MISSION


@dataclass
class Modes:
    """Arming, flight and custom mode of the mock."""

    armed: bool = False
    flying: bool = False
    custom_mode: int = 0


class Commands:
    """The mock's command handler.

    Args:
        autopilot: the family (how custom modes are spelt).
        modes: the state arming and mode commands change.
        missions: the mission (its items and current item).
        rates: the telemetry streams ``SET_MESSAGE_INTERVAL`` changes.
        message: builds the message of a ``MAVLINK_MSG_ID`` on request, at a time (None:
            not available).
    """

    def __init__(
        self,
        autopilot: Autopilot,
        modes: Modes,
        missions: MissionServer,
        rates: StreamRates,
        message: Callable[[int, float], Message | None],
    ) -> None:
        self.autopilot = autopilot
        self.modes = modes
        self.missions = missions
        self.rates = rates
        self.message = message
        self._handlers: dict[int, Callable[[Message, float], Reply]] = {
            _M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            _M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            _M.MAV_CMD_GET_HOME_POSITION: self._send_one(_M.MAVLINK_MSG_ID_HOME_POSITION),
            _M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._send_one(
                _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            ),
            _M.MAV_CMD_MISSION_START: self._mission_start,
            _M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            _M.MAV_CMD_DO_SET_MODE: self._set_mode,
            _M.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_current,
        }

    @property
    def in_auto_mission(self) -> bool:
        """True in the custom mode that flies the mission."""
        return self.modes.custom_mode == auto_mission_mode(self.autopilot)

    def handle(self, msg: Message, now: float) -> Reply:
        """Run one ``COMMAND_LONG``; return its result and the messages that follow."""
        handler = self._handlers.get(int(msg.command))
        if handler is None:
            return _M.MAV_RESULT_UNSUPPORTED, []
        return handler(msg, now)

    def _set_message_interval(self, msg: Message, now: float) -> Reply:
        self.rates.set_interval(int(msg.param1), float(msg.param2), now)
        return _M.MAV_RESULT_ACCEPTED, []

    def _request_message(self, msg: Message, now: float) -> Reply:
        one = self.message(int(msg.param1), now)
        if one is None:
            return _M.MAV_RESULT_UNSUPPORTED, []
        return _M.MAV_RESULT_ACCEPTED, [one]

    def _send_one(self, msg_id: int) -> Callable[[Message, float], Reply]:
        def handler(_msg: Message, now: float) -> Reply:
            one = self.message(msg_id, now)
            return _M.MAV_RESULT_ACCEPTED, [] if one is None else [one]

        return handler

    def _mission_start(self, msg: Message, _now: float) -> Reply:
        if not self.missions.user_items:
            return _M.MAV_RESULT_DENIED, []
        first = int(msg.param1)
        self.missions.current = first if first > 0 else self.missions.first_seq
        self.modes.custom_mode = auto_mission_mode(self.autopilot)
        self.modes.armed = True
        self.modes.flying = True
        return _M.MAV_RESULT_ACCEPTED, []

    def _update_flying(self) -> None:
        m = self.modes
        m.flying = m.armed and self.in_auto_mission and bool(self.missions.user_items)

    def _arm_disarm(self, msg: Message, _now: float) -> Reply:
        self.modes.armed = bool(round(msg.param1))
        self._update_flying()
        return _M.MAV_RESULT_ACCEPTED, []

    def _set_mode(self, msg: Message, _now: float) -> Reply:
        p2 = 0 if math.isnan(msg.param2) else int(msg.param2)
        p3 = 0 if math.isnan(msg.param3) else int(msg.param3)
        if self.autopilot is Autopilot.ARDUPILOT:
            self.modes.custom_mode = p2
        else:
            self.modes.custom_mode = (p2 << 16) | (p3 << 24)
        self._update_flying()
        return _M.MAV_RESULT_ACCEPTED, []

    def _set_current(self, msg: Message, _now: float) -> Reply:
        self.missions.current = int(msg.param1)
        return _M.MAV_RESULT_ACCEPTED, []
