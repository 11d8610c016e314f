"""Vehicle connection URLs: parsing, validation, and the two spellings.

Accepted forms (pymavlink's spelling, and MAVSDK's with ``://``):

=================  ==============================  ================================
kind               pymavlink                       MAVSDK
=================  ==============================  ================================
listen on UDP      ``udpin:127.0.0.1:14550``       ``udpin://127.0.0.1:14550``
send to UDP        ``udpout:127.0.0.1:14550``      ``udpout://127.0.0.1:14550``
connect TCP        ``tcp:127.0.0.1:5760``          ``tcpout://127.0.0.1:5760``
listen on TCP      ``tcpin:127.0.0.1:5760``        ``tcpin://127.0.0.1:5760``
serial             ``serial:/dev/ttyUSB0:57600``   ``serial:///dev/ttyUSB0:57600``
=================  ==============================  ================================

Any host is accepted (the user decides where the vehicle is); defaults and tests use
127.0.0.1. Port 0 is allowed only for listening URLs (the OS picks a free port).
"""

from __future__ import annotations

import ipaddress
import re
from dataclasses import dataclass
from typing import Literal

from links.mavlink.errors import UrlError

Scheme = Literal["udpin", "udpout", "tcp", "tcpin", "serial"]

_SCHEMES: tuple[str, ...] = ("udpin", "udpout", "tcp", "tcpin", "serial")
_MAVSDK_TO_PYMAVLINK = {
    "udpin": "udpin",
    "udpout": "udpout",
    "tcpout": "tcp",
    "tcp": "tcp",
    "tcpin": "tcpin",
    "serial": "serial",
}
_PYMAVLINK_TO_MAVSDK = {"udpin": "udpin", "udpout": "udpout", "tcp": "tcpout", "tcpin": "tcpin"}
_HOSTNAME = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?$")
_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1500000)


@dataclass(frozen=True, slots=True)
class LinkUrl:
    """A parsed connection URL.

    Attributes:
        scheme: ``udpin``, ``udpout``, ``tcp`` (connect), ``tcpin`` (listen), ``serial``.
        host: IP address or host name (network schemes), else ``""``.
        port: port number (network schemes), else 0.
        device: serial device path (serial only), else ``""``.
        baud: serial baud rate (serial only), else 0.
    """

    scheme: Scheme
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    @property
    def listens(self) -> bool:
        """True for URLs that wait for the peer (``udpin``, ``tcpin``)."""
        return self.scheme in ("udpin", "tcpin")

    def pymavlink(self) -> str:
        """pymavlink's device string (``udpin:127.0.0.1:14550``, ``/dev/ttyUSB0``)."""
        if self.scheme == "serial":
            return self.device
        return f"{self.scheme}:{self.host}:{self.port}"

    def mavsdk(self) -> str:
        """MAVSDK 4's connection URL (``udpin://127.0.0.1:14550``, ``tcpout://…``)."""
        if self.scheme == "serial":
            return f"serial://{self.device}:{self.baud}"
        return f"{_PYMAVLINK_TO_MAVSDK[self.scheme]}://{self.host}:{self.port}"

    def with_port(self, port: int) -> LinkUrl:
        """The same URL with another port (after binding port 0)."""
        return LinkUrl(self.scheme, self.host, port, self.device, self.baud)

    def __str__(self) -> str:
        if self.scheme == "serial":
            return f"serial:{self.device}:{self.baud}"
        return self.pymavlink()


def _check_host(url: str, host: str) -> str:
    if not host:
        raise UrlError(url, "missing host (write e.g. 127.0.0.1)")
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if not _HOSTNAME.match(host):
            raise UrlError(url, f"host {host!r} is neither an IP address nor a host name") from None
    return host


def _check_port(url: str, text: str, *, listening: bool) -> int:
    if not text.isdigit():
        raise UrlError(url, f"port {text!r} is not a number")
    port = int(text)
    if port > 65535 or (port == 0 and not listening):
        raise UrlError(url, f"port {port} out of range (1..65535)")
    return port


def parse_url(url: str) -> LinkUrl:
    """Parse and validate a connection URL in either spelling (see the module table).

    Raises:
        UrlError: unknown scheme, missing or bad host/port, bad baud rate; the message
            says which part.
    """
    if not isinstance(url, str) or not url.strip():
        raise UrlError(str(url), "empty URL")
    text = url.strip()
    if "://" in text:
        scheme_raw, rest = text.split("://", 1)
        scheme = _MAVSDK_TO_PYMAVLINK.get(scheme_raw.lower())
        if scheme is None:
            raise UrlError(url, f"unknown scheme {scheme_raw!r}")
    else:
        if ":" not in text:
            raise UrlError(url, f"no scheme (one of {', '.join(_SCHEMES)})")
        scheme_raw, rest = text.split(":", 1)
        scheme = scheme_raw.lower()
        if scheme not in _SCHEMES:
            raise UrlError(url, f"unknown scheme {scheme_raw!r} (one of {', '.join(_SCHEMES)})")
    if scheme == "serial":
        device, sep, baud_text = rest.rpartition(":")
        if not sep:
            device, baud_text = rest, "57600"
        if not device.startswith("/") and not device.upper().startswith("COM"):
            raise UrlError(url, f"serial device {device!r} is not a path")
        if not baud_text.isdigit() or int(baud_text) not in _BAUDS:
            raise UrlError(url, f"baud rate {baud_text!r} not one of {_BAUDS}")
        return LinkUrl("serial", device=device, baud=int(baud_text))
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        raise UrlError(url, "expected HOST:PORT after the scheme")
    host = host.strip("[]")
    listening = scheme in ("udpin", "tcpin")
    return LinkUrl(
        scheme,  # type: ignore[arg-type]
        host=_check_host(url, host),
        port=_check_port(url, port_text, listening=listening),
    )
