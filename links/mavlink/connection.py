"""Opening a pymavlink connection for a :class:`~links.mavlink.urls.LinkUrl`.

pymavlink does the sockets and the serial port (through pyserial); this module picks
the class, and makes the end of a link an error instead of what pymavlink does by
default: on a TCP EOF it prints "EOF on TCP socket" on every read (hundreds of
thousands of lines a second), on a reset it prints and raises ``ConnectionResetError``,
and as a TCP server it waits silently for the next client. Here each of these raises
:class:`~links.mavlink.errors.LinkClosedError` once, naming the URL; a serial device
that fails (unplugged) does too.
"""

from __future__ import annotations

import errno
import socket
from typing import Any

from links.mavlink.codec import mavutil
from links.mavlink.errors import LinkClosedError, MavlinkConnectionError
from links.mavlink.urls import LinkUrl

_RESET = (errno.ECONNRESET, errno.EPIPE, errno.ECONNABORTED, errno.ENOTCONN)


class _Tcp(mavutil.mavtcp):  # type: ignore[misc]
    """pymavlink's TCP client whose end raises :class:`LinkClosedError`."""

    def handle_eof(self) -> None:
        raise LinkClosedError(f"the vehicle closed the link (EOF on {self.url})")

    def handle_disconnect(self) -> None:
        raise LinkClosedError(f"the vehicle reset the link ({self.url})")

    def recv(self, n: int | None = None) -> bytes:
        if self.port is None:
            raise LinkClosedError(f"the link {self.url} is closed")
        return super().recv(n)  # type: ignore[no-any-return]


class _TcpIn(mavutil.mavtcpin):  # type: ignore[misc]
    """pymavlink's TCP server (one client) whose client's end raises."""

    def recv(self, n: int | None = None) -> bytes:
        if self.port is None:
            try:
                self.port, _ = self.listen.accept()
            except (BlockingIOError, InterruptedError):
                return b""
            self.port.setsockopt(socket.SOL_TCP, socket.TCP_NODELAY, 1)
            self.port.setblocking(False)
            self.fd = self.port.fileno()
        try:
            data: bytes = self.port.recv(n or self.mav.bytes_needed())
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            if exc.errno in _RESET:
                raise LinkClosedError(f"the vehicle reset the link ({self.url})") from None
            raise
        if not data:
            raise LinkClosedError(f"the vehicle closed the link (EOF on {self.url})")
        return data

    def write(self, buf: bytes) -> None:
        if self.port is None:
            return
        try:
            self.port.send(buf)
        except (BlockingIOError, InterruptedError):
            pass
        except OSError as exc:
            if exc.errno in _RESET:
                raise LinkClosedError(f"the vehicle reset the link ({self.url})") from None
            raise


class _Serial(mavutil.mavserial):  # type: ignore[misc]
    """pymavlink's serial port whose failure (device gone) raises."""

    def recv(self, n: int | None = None) -> bytes:
        try:
            return super().recv(n)  # type: ignore[no-any-return]
        except (OSError, _serial_exception()) as exc:
            raise LinkClosedError(f"serial device {self.device} failed: {exc}") from None

    def write(self, buf: bytes) -> int:
        try:
            return super().write(buf)  # type: ignore[no-any-return]
        except (OSError, _serial_exception()) as exc:
            raise LinkClosedError(f"serial device {self.device} failed: {exc}") from None


def _serial_exception() -> type[Exception]:
    import serial  # pyserial, a dependency

    return serial.SerialException  # type: ignore[no-any-return]


def open_connection(url: LinkUrl, *, source_system: int, source_component: int) -> Any:
    """A pymavlink connection (``mavfile``) for ``url`` speaking as the given ids.

    Raises:
        MavlinkConnectionError: the socket or device cannot be opened (the reason says
            why: refused, no such device, pyserial missing).
    """
    ids = {"source_system": source_system, "source_component": source_component}
    try:
        if url.scheme == "serial":
            try:
                import serial  # noqa: F401 - pymavlink needs pyserial for serial ports
            except ImportError:
                raise MavlinkConnectionError(
                    f"cannot open {url}: the pyserial package is not installed"
                ) from None
            conn = _Serial(url.device, baud=url.baud, **ids)
        elif url.scheme == "tcp":
            conn = _Tcp(f"{url.host}:{url.port}", retries=0, **ids)
        elif url.scheme == "tcpin":
            conn = _TcpIn(f"{url.host}:{url.port}", **ids)
        else:
            conn = mavutil.mavlink_connection(url.pymavlink(), **ids)
    except MavlinkConnectionError:
        raise
    except Exception as exc:  # pymavlink raises OSError, ValueError, SerialException
        raise MavlinkConnectionError(f"cannot open {url}: {exc}") from exc
    conn.url = str(url)
    return conn
