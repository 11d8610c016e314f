"""The mock vehicle endpoint: :class:`~links.mavlink.mock.autopilot.MockAutopilot` on a
real socket.

It listens on a pymavlink URL (``udpin:127.0.0.1:14550`` or ``tcpin:127.0.0.1:5760``;
port 0 picks a free port, see :attr:`MockVehicle.client_url`) — or, like PX4 SITL, sends
to a GCS that listens (``udpout:127.0.0.1:14540``), or talks on a serial device
(``/dev/pts/3,57600``: one end of a pseudo-terminal pair in tests) — and speaks
MAVLink 2 from component 1 (``MAV_COMP_ID_AUTOPILOT1``), which is what MAVSDK needs to
find it. Over UDP it answers the address that last wrote to it; over TCP it accepts one
GCS at a time, and ends that GCS's connection when ``Faults.hang_up`` says so (a close:
EOF; or a reset: RST).

Used in tests as a context manager running in a thread::

    with MockVehicle("udpin:127.0.0.1:0", MockConfig(persona=Persona.ardupilot())) as mock:
        link = PymavlinkVehicle.connect(mock.client_url)
        mock.wait_until(lambda ap: not ap.flying, timeout_s=60)   # a condition, not a sleep

and as a process by ``parallax mock-vehicle``, which calls :meth:`MockVehicle.serve`.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

from links.mavlink.codec import dialect, mavutil
from links.mavlink.errors import MavlinkConnectionError, UrlError
from links.mavlink.mock.autopilot import MockAutopilot
from links.mavlink.mock.config import MockConfig
from links.mavlink.urls import LinkUrl, parse_url

_M = dialect

IDLE_WAIT_S = 0.05
"""Longest wait for a message between two ticks. The wait ends as soon as a message
arrives, so replies are not delayed by it; it only bounds the ticks of an idle mock (its
streams, at 1–2 Hz by default, and its flight). A 5 ms wait made 19 idle mocks, the
local demo's, take a fifth of this 2-core machine from the planner nodes beside them."""


def _own_udp_port(conn: Any, host: str) -> None:
    """Give pymavlink's ``udpin`` connection a port no other socket holds.

    pymavlink sets ``SO_REUSEADDR`` before it binds, and on Linux two UDP sockets that
    both set it can be given the same ephemeral port for port 0 (about 1 in 20 of 3000
    binds here): two mock vehicles of one demo then share a port, and one node uploads
    to the other's vehicle. A socket bound without the option gets a port of its own,
    so for port 0 the mock swaps its socket for one bound that way.
    """
    own = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        own.bind((host, 0))
    except OSError:
        own.close()
        raise
    own.setblocking(False)  # Python's sockets are already not inherited by children
    conn.port.close()
    conn.port = own
    conn.fd = own.fileno()


class MockVehicle:
    """A mock vehicle serving one listening URL.

    Args:
        listen: ``udpin:HOST:PORT`` or ``tcpin:HOST:PORT`` (port 0: any free port).
        config: the vehicle and its faults.
        clock: monotonic clock in seconds (tests may pass their own).
    """

    def __init__(
        self,
        listen: str | LinkUrl,
        config: MockConfig | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        url = parse_url(listen) if isinstance(listen, str) else listen
        if url.scheme not in ("udpin", "tcpin", "udpout", "serial"):
            raise UrlError(
                str(listen),
                "the mock vehicle listens (udpin:, tcpin:), sends to a GCS (udpout:) or "
                "talks on a serial device",
            )
        self.listen_url = url
        self.config = config or MockConfig()
        self.clock = clock
        self.autopilot = MockAutopilot(self.config, clock())
        self.lock = threading.Lock()
        self._ticked = threading.Condition(self.lock)
        self._conn: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.bound_url: LinkUrl = url

    # -- lifecycle ------------------------------------------------------------------------
    def open(self) -> MockVehicle:
        """Bind the socket (without serving yet); fills :attr:`bound_url`."""
        try:
            self._conn = mavutil.mavlink_connection(
                self.listen_url.pymavlink(),
                baud=self.listen_url.baud or 57600,
                source_system=self.config.sysid,
                source_component=_M.MAV_COMP_ID_AUTOPILOT1,
            )
            if self.listen_url.scheme == "udpin" and self.listen_url.port == 0:
                _own_udp_port(self._conn, self.listen_url.host)
        except Exception as exc:  # OSError, or pyserial's SerialException
            raise MavlinkConnectionError(
                f"mock vehicle cannot listen on {self.listen_url}: {exc}"
            ) from exc
        if self.listen_url.scheme in ("udpout", "serial"):
            self.bound_url = self.listen_url  # we send to the GCS's port, as PX4 SITL does
            return self
        sock = self._conn.listen if self.listen_url.scheme == "tcpin" else self._conn.port
        self.bound_url = self.listen_url.with_port(sock.getsockname()[1])
        return self

    @property
    def client_url(self) -> str:
        """The pymavlink URL a GCS uses to reach this mock (``udpout:…`` or ``tcp:…``)."""
        u = self.bound_url
        if u.scheme == "serial":
            raise UrlError(str(u), "a serial mock's client is at the other end of its line")
        scheme = {"udpin": "udpout", "tcpin": "tcp", "udpout": "udpin"}[u.scheme]
        host = "127.0.0.1" if u.host in ("0.0.0.0", "") else u.host
        return f"{scheme}:{host}:{u.port}"

    @property
    def mavsdk_url(self) -> str:
        """The MAVSDK URL a GCS uses to reach this mock (``udpout://…`` or ``tcpout://…``)."""
        return parse_url(self.client_url).mavsdk()

    def start(self) -> MockVehicle:
        """Bind (if needed) and serve in a daemon thread."""
        if self._conn is None:
            self.open()
        self._stop.clear()
        self._thread = threading.Thread(
            target=self.serve, name=f"mock-vehicle-{self.config.sysid}", daemon=True
        )
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop serving and close the socket. Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
        if self._conn is not None:
            try:
                self._conn.close()
            finally:
                self._conn = None

    def __enter__(self) -> MockVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait_until(self, predicate: Callable[[MockAutopilot], bool], timeout_s: float) -> bool:
        """Wait until ``predicate(autopilot)`` holds, checked after each of the mock's
        ticks (under :attr:`lock`); False if it still does not after ``timeout_s``."""
        with self._ticked:
            return self._ticked.wait_for(lambda: predicate(self.autopilot), timeout_s)

    # -- serving --------------------------------------------------------------------------
    def serve(self, stop: threading.Event | None = None) -> None:
        """Serve until ``stop`` (or :meth:`stop`) is set. Blocks."""
        if self._conn is None:
            self.open()
        stop_event = stop or self._stop
        conn = self._conn
        while not stop_event.is_set() and not self._stop.is_set():
            now = self.clock()
            with self.lock:
                for _ in range(200):
                    msg = conn.recv_msg()
                    if msg is None:
                        break
                    self.autopilot.handle(msg, now)
                if self.autopilot.hang_up is not None:
                    self._hang_up(conn, self.autopilot.hang_up)
                    self.autopilot.mission_server.hang_up = None
                out = self.autopilot.tick(now)
                self._ticked.notify_all()
            for m in out:
                with contextlib.suppress(OSError):  # the peer went away
                    conn.mav.send(m)
            conn.select(IDLE_WAIT_S)

    @staticmethod
    def _hang_up(conn: Any, how: str) -> None:
        """End the TCP client's connection: close it (EOF) or reset it (RST)."""
        client = getattr(conn, "port", None)
        if not isinstance(client, socket.socket) or getattr(conn, "listen", None) is None:
            return  # only a TCP server's client can be hung up on
        if how == "reset":
            client.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        client.close()
        conn.port = None
        conn.fd = conn.listen.fileno()
