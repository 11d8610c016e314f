"""Vehicle connection URLs: every form users type, validated, in both backends' spelling.

Accepted forms (pymavlink's spelling, MAVSDK's with ``://``; ``udp:``/``udp://`` and
``tcp://`` are the older spellings of each):

=====================  ==================================  ==================================
kind                   pymavlink                           MAVSDK
=====================  ==================================  ==================================
listen on UDP          ``udpin:127.0.0.1:14550``,          ``udpin://127.0.0.1:14550``,
                       ``udp:127.0.0.1:14550``             ``udp://127.0.0.1:14550``
send to UDP            ``udpout:10.0.0.2:14550``           ``udpout://10.0.0.2:14550``
broadcast on UDP       ``udpbcast:10.0.0.255:14550``       (none: pymavlink only)
connect TCP            ``tcp:127.0.0.1:5760``              ``tcpout://…``, ``tcp://…``
listen on TCP          ``tcpin:127.0.0.1:5760``            ``tcpin://127.0.0.1:5760``
serial                 ``/dev/ttyAMA0,921600``, ``COM3``,  ``serial:///dev/ttyAMA0:921600``,
                       ``serial:/dev/ttyUSB0:57600``       ``serial://COM3:57600``
=====================  ==================================  ==================================

A serial device without a baud rate runs at 57600. Any host is accepted (the user
decides where the vehicle is); a listening URL on every interface (``0.0.0.0``, or an
empty host as in ``udpin://:14540``) parses, but :func:`check_bind` refuses it unless
the caller opts in. Port 0 is allowed only for listening URLs (the OS picks a free one).
"""

from __future__ import annotations

import ipaddress
import re
from dataclasses import dataclass
from typing import Literal

from links.mavlink.errors import UrlError

Scheme = Literal["udpin", "udpout", "udpbcast", "tcp", "tcpin", "serial"]

_PYMAVLINK_SCHEMES = {
    "udpin": "udpin",
    "udp": "udpin",  # pymavlink: udp: listens unless told otherwise
    "udpout": "udpout",
    "udpbcast": "udpbcast",
    "tcp": "tcp",
    "tcpin": "tcpin",
    "serial": "serial",
}
_MAVSDK_SCHEMES = {
    "udpin": "udpin",
    "udp": "udpin",  # MAVSDK < 2: udp:// listens
    "udpout": "udpout",
    "tcpout": "tcp",
    "tcp": "tcp",  # MAVSDK < 2: tcp:// connects
    "tcpin": "tcpin",
    "serial": "serial",
}
_PYMAVLINK_TO_MAVSDK = {"udpin": "udpin", "udpout": "udpout", "tcp": "tcpout", "tcpin": "tcpin"}
_LISTENING = ("udpin", "tcpin")
_ALL_INTERFACES = ("0.0.0.0", "")
_HOSTNAME = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?$")
_WINDOWS_PORT = re.compile(r"^COM[0-9]{1,3}$", re.IGNORECASE)
BAUD_RATES = (
    1200, 2400, 4800, 9600, 19200, 38400, 57600, 111100, 115200, 230400, 256000, 460800,
    500000, 921600, 1000000, 1500000, 2000000, 3000000,
)  # fmt: skip
"""Baud rates a serial URL may name."""
DEFAULT_BAUD = 57600
"""Baud rate of a serial URL that names none (the telemetry radios' rate)."""


@dataclass(frozen=True, slots=True)
class LinkUrl:
    """A parsed connection URL.

    Attributes:
        scheme: ``udpin``, ``udpout``, ``udpbcast``, ``tcp`` (connect), ``tcpin``
            (listen), ``serial``.
        host: IPv4 address or host name (network schemes; ``0.0.0.0``: every interface).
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
        return self.scheme in _LISTENING

    @property
    def binds_all_interfaces(self) -> bool:
        """True for a listening URL on every interface (``0.0.0.0`` or no host)."""
        return self.listens and self.host in _ALL_INTERFACES

    @property
    def speaks_first(self) -> bool:
        """True when the vehicle learns of us only from what we send (UDP out, broadcast)."""
        return self.scheme in ("udpout", "udpbcast")

    def pymavlink(self) -> str:
        """pymavlink's device string (``udpin:127.0.0.1:14550``, ``/dev/ttyUSB0``)."""
        if self.scheme == "serial":
            return self.device
        return f"{self.scheme}:{self.host}:{self.port}"

    def mavsdk(self) -> str:
        """MAVSDK 4's connection URL (``udpin://127.0.0.1:14550``, ``tcpout://…``).

        Raises:
            UrlError: ``udpbcast`` has no MAVSDK spelling.
        """
        if self.scheme == "serial":
            return f"serial://{self.device}:{self.baud}"
        if self.scheme not in _PYMAVLINK_TO_MAVSDK:
            raise UrlError(str(self), "MAVSDK has no UDP broadcast; use the pymavlink backend")
        return f"{_PYMAVLINK_TO_MAVSDK[self.scheme]}://{self.host}:{self.port}"

    def with_port(self, port: int) -> LinkUrl:
        """The same URL with another port (after binding port 0)."""
        return LinkUrl(self.scheme, self.host, port, self.device, self.baud)

    def __str__(self) -> str:
        if self.scheme == "serial":
            return f"serial:{self.device}:{self.baud}"
        return self.pymavlink()


def _check_host(url: str, host: str, *, listening: bool) -> str:
    if not host:
        if listening:
            return "0.0.0.0"  # udpin://:14540: MAVSDK's spelling of every interface
        raise UrlError(url, "missing host (write e.g. 127.0.0.1)")
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        if not _HOSTNAME.match(host):
            raise UrlError(url, f"host {host!r} is neither an IP address nor a host name") from None
        return host
    if address.version == 6:
        raise UrlError(url, f"IPv6 address {host!r}: the MAVLink links speak IPv4 only")
    return host


def _check_port(url: str, text: str, *, listening: bool) -> int:
    if not text.isdigit():
        raise UrlError(url, f"port {text!r} is not a number")
    port = int(text)
    if port > 65535 or (port == 0 and not listening):
        raise UrlError(url, f"port {port} out of range (1..65535)")
    return port


def _is_device(text: str) -> bool:
    return text.startswith("/") or bool(_WINDOWS_PORT.match(text))


def _serial(url: str, device: str, baud_text: str | None) -> LinkUrl:
    if not _is_device(device):
        raise UrlError(url, f"serial device {device!r} is not a path (/dev/…) or COMn")
    if baud_text is None or baud_text == "":
        return LinkUrl("serial", device=device, baud=DEFAULT_BAUD)
    if not baud_text.isdigit() or int(baud_text) not in BAUD_RATES:
        raise UrlError(url, f"baud rate {baud_text!r} not one of {BAUD_RATES}")
    return LinkUrl("serial", device=device, baud=int(baud_text))


def _split_scheme(url: str, text: str) -> tuple[str, str]:
    """(internal scheme, rest) of a URL with a scheme."""
    if "://" in text:
        raw, rest = text.split("://", 1)
        table, spelling = _MAVSDK_SCHEMES, "MAVSDK"
    else:
        raw, _, rest = text.partition(":")
        table, spelling = _PYMAVLINK_SCHEMES, "pymavlink"
    scheme = table.get(raw.lower())
    if scheme is None:
        raise UrlError(url, f"unknown {spelling} scheme {raw!r} (one of {', '.join(table)})")
    return scheme, rest


def parse_url(url: str) -> LinkUrl:
    """Parse and validate a connection URL in any spelling of the module table.

    Raises:
        UrlError: unknown scheme, missing or bad host/port, bad device or baud rate;
            the message says which part.
    """
    if not isinstance(url, str) or not url.strip():
        raise UrlError(str(url), "empty URL")
    text = url.strip()
    if _is_device(text.split(",")[0]):  # pymavlink's bare serial device: /dev/ttyX[,BAUD]
        device, _, baud = text.partition(",")
        return _serial(url, device, baud)
    if ":" not in text:
        raise UrlError(url, "no scheme (e.g. udpin:, tcp:, udpin://) and not a serial device")
    scheme, rest = _split_scheme(url, text)
    if scheme == "serial":
        device, sep, baud = rest.rpartition("," if "," in rest else ":")
        if not sep or not _is_device(device):
            device, baud = rest, ""
        return _serial(url, device, baud)
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        raise UrlError(url, "expected HOST:PORT after the scheme")
    listening = scheme in _LISTENING
    return LinkUrl(
        scheme,  # type: ignore[arg-type]
        host=_check_host(url, host.strip("[]"), listening=listening),
        port=_check_port(url, port_text, listening=listening),
    )


def check_bind(url: LinkUrl, *, allow_all_interfaces: bool = False) -> LinkUrl:
    """``url``, unless it listens on every interface without the caller's opt-in.

    Raises:
        UrlError: a listening URL on ``0.0.0.0`` (or with no host) and
            ``allow_all_interfaces`` is false.
    """
    if url.binds_all_interfaces and not allow_all_interfaces:
        raise UrlError(
            str(url),
            "listens on every interface: name one (e.g. 127.0.0.1 or the radio's "
            "address) or opt in explicitly (--allow-non-loopback)",
        )
    return url
