"""Telling systemd how the node is: readiness, status, watchdog, stopping (sd_notify).

A unit with ``Type=notify`` passes ``$NOTIFY_SOCKET`` (a Unix datagram socket; a name
starting with ``@`` is in the abstract namespace) and, with ``WatchdogSec=``,
``$WATCHDOG_USEC``. :class:`Notifier` sends the protocol's ``KEY=VALUE`` lines there:
``READY=1`` once the node is up, ``STATUS=…`` as its phase changes, ``WATCHDOG=1``
every half watchdog period while its event loop runs (:meth:`Notifier.watchdog`, a task
of the node's task group: a loop that hangs stops the pings and systemd restarts the
service), ``STOPPING=1`` when it stops. Without ``$NOTIFY_SOCKET`` every call does
nothing, so the same node runs under systemd, in a shell and in tests.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import socket
from collections.abc import Mapping

log = logging.getLogger("parallax.node")


class Notifier:
    """The sd_notify client.

    Args:
        environ: where ``NOTIFY_SOCKET``, ``WATCHDOG_USEC`` and ``WATCHDOG_PID`` are read
            (default: ``os.environ``).

    Attributes:
        address: the socket address, or None (not under systemd).
        watchdog_s: the watchdog period, seconds, or None (no watchdog asked for).
        sent: every message sent (for tests and the log).
    """

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        path = env.get("NOTIFY_SOCKET", "")
        self.address: str | None = None
        if path.startswith("@"):
            self.address = "\0" + path[1:]
        elif path.startswith("/"):
            self.address = path
        self.watchdog_s = _watchdog_s(env)
        self.sent: list[str] = []
        self._sock: socket.socket | None = None

    @property
    def active(self) -> bool:
        return self.address is not None

    def notify(self, **fields: str | int) -> bool:
        """Send ``KEY=VALUE`` lines (``notify(READY=1, STATUS="joining")``); True if sent.

        Failures are logged once and never raised: systemd's absence must not stop a UAV.
        """
        if self.address is None:
            return False
        text = "\n".join(f"{key}={value}" for key, value in fields.items())
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto(text.encode(), self.address)
        except OSError as exc:
            log.warning("sd_notify to %r failed (%s); no more notifications", self.address, exc)
            self.address = None
            return False
        self.sent.append(text)
        return True

    def ready(self, status: str) -> None:
        self.notify(READY=1, STATUS=status)

    def status(self, status: str) -> None:
        self.notify(STATUS=status)

    def stopping(self, status: str = "stopping") -> None:
        self.notify(STOPPING=1, STATUS=status)

    async def watchdog(self, stop: asyncio.Event) -> None:
        """Ping the watchdog every half period until ``stop`` is set."""
        if self.watchdog_s is None or not self.active:
            return
        period = self.watchdog_s / 2
        while not stop.is_set():
            self.notify(WATCHDOG=1)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), period)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def _watchdog_s(env: Mapping[str, str]) -> float | None:
    """``$WATCHDOG_USEC`` in seconds, if it is meant for this process."""
    usec = env.get("WATCHDOG_USEC", "")
    pid = env.get("WATCHDOG_PID", "")
    if not usec.isdigit() or int(usec) == 0:
        return None
    if pid and pid.isdigit() and int(pid) != os.getpid():
        return None
    return int(usec) / 1e6
