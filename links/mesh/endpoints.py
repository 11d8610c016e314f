"""Zenoh endpoint strings, checked without importing Zenoh (the CLI checks flags early)."""

from __future__ import annotations

import ipaddress
import re

ENDPOINT_RE = re.compile(r"(tcp|udp|tls|quic)/(\[[0-9a-fA-F:.]+\]|[^:/\[\]]+):(\d{1,5})")


def is_loopback_endpoint(endpoint: str) -> bool:
    """True if ``endpoint`` is ``<proto>/<loopback address>:<port>`` (127.0.0.0/8, ::1).

    Host names (even ``localhost``) are not accepted: they may resolve elsewhere.
    """
    m = ENDPOINT_RE.fullmatch(endpoint)
    if m is None:
        return False
    host = m.group(2).strip("[]")
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
