"""Exceptions of :mod:`links.mavlink`.

One tree, rooted at :class:`MavlinkError`:

- :class:`UrlError` — a connection URL is malformed (also a ``ValueError``).
- :class:`MavlinkConnectionError` — a link could not be opened.
- :class:`LinkClosedError` — an open link ended (TCP EOF or reset, serial device gone);
  a subclass of :class:`MavlinkConnectionError`.
- :class:`MavlinkTimeoutError` — the vehicle did not answer in time (no heartbeat, no
  position, a mission transfer ran out of retries); carries ``what`` and ``timeout_s``.
- :class:`NoPositionError` — no position fit to use (no 3D fix, estimator not ready, no
  home, (0, 0)) arrived before the timeout; a subclass of :class:`MavlinkTimeoutError`.
- :class:`MissionNackError` — the vehicle refused a mission transfer with a
  ``MISSION_ACK`` other than ``MAV_MISSION_ACCEPTED``; carries the ``MAV_MISSION_RESULT``
  value and its name.
- :class:`MissionProtocolError` — the other side broke the mission protocol (wrong
  sequence, wrong mission type, premature ACK, an item asked for too often).
- :class:`MissionTooLongError` — a read-back's MISSION_COUNT exceeds what it accepts;
  a subclass of :class:`MissionProtocolError`, carries ``count`` and ``limit``.
- :class:`MissionMismatchError` — the read-back mission differs from the uploaded one;
  carries the list of differences.
- :class:`CommandError` — a ``COMMAND_LONG`` was answered with a failing ``COMMAND_ACK``.
- :class:`BackendError` — the MAVSDK backend reported a failure it gives no detail on.
"""

from __future__ import annotations


class MavlinkError(Exception):
    """Base of every error raised by :mod:`links.mavlink`."""


class UrlError(MavlinkError, ValueError):
    """A connection URL is malformed.

    Attributes:
        url: the URL as given.
        reason: what is wrong with it.
    """

    def __init__(self, url: str, reason: str) -> None:
        self.url = url
        self.reason = reason
        super().__init__(f"bad connection URL {url!r}: {reason}")


class MavlinkConnectionError(MavlinkError):
    """A link could not be opened (socket error, serial device missing)."""


class LinkClosedError(MavlinkConnectionError):
    """An open link ended: the vehicle closed or reset the TCP connection, or the
    serial device failed."""


class MavlinkTimeoutError(MavlinkError, TimeoutError):
    """Nothing (valid) arrived in time.

    Attributes:
        what: what was awaited, in words ("heartbeat", "MISSION_REQUEST for item 3").
        timeout_s: the time waited in total, in seconds.
    """

    def __init__(self, what: str, timeout_s: float, detail: str = "") -> None:
        self.what = what
        self.timeout_s = timeout_s
        msg = f"timed out after {timeout_s:.2f} s waiting for {what}"
        super().__init__(f"{msg}: {detail}" if detail else msg)


class NoPositionError(MavlinkTimeoutError):
    """No position fit to use arrived (see :mod:`links.mavlink.readiness`)."""


class MissionNackError(MavlinkError):
    """The vehicle answered a mission transfer with a failing ``MISSION_ACK``.

    Attributes:
        result: the ``MAV_MISSION_RESULT`` value.
        result_name: its name, e.g. ``"MAV_MISSION_NO_SPACE"``.
        operation: ``"upload"`` or ``"download"``.
    """

    def __init__(self, result: int, result_name: str, operation: str = "upload") -> None:
        self.result = int(result)
        self.result_name = result_name
        self.operation = operation
        super().__init__(f"mission {operation} refused by the vehicle: {result_name} ({result})")


class MissionProtocolError(MavlinkError):
    """The other side broke the mission protocol."""


class MissionTooLongError(MissionProtocolError):
    """A read-back announced more items than it accepts.

    Attributes:
        count: the MISSION_COUNT the vehicle sent.
        limit: the most items accepted.
    """

    def __init__(self, count: int, limit: int) -> None:
        self.count = int(count)
        self.limit = int(limit)
        super().__init__(
            f"the vehicle reports {self.count} mission items, more than the {self.limit} "
            "this read-back accepts"
        )


class MissionMismatchError(MavlinkError):
    """The mission read back differs from the one uploaded.

    Attributes:
        differences: one line per difference, e.g. ``"item 2: z 120.0 != 121.5"``.
    """

    def __init__(self, differences: list[str]) -> None:
        self.differences = list(differences)
        super().__init__("mission read back differs: " + "; ".join(self.differences))


class CommandError(MavlinkError):
    """A command was refused.

    Attributes:
        command: the ``MAV_CMD`` name.
        result_name: the ``MAV_RESULT`` name.
    """

    def __init__(self, command: str, result_name: str) -> None:
        self.command = command
        self.result_name = result_name
        super().__init__(f"{command} refused: {result_name}")


class BackendError(MavlinkError):
    """A backend (MAVSDK) failed with a result that maps to no finer error."""
