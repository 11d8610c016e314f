"""Loopback ports for the local formation demo, tests and benchmarks."""

from __future__ import annotations

import contextlib
import socket


def free_loopback_port() -> int:
    """A TCP port free on 127.0.0.1 right now (another process may take it later)."""
    return free_loopback_ports(1)[0]


def free_loopback_ports(n: int) -> list[int]:
    """``n`` different TCP ports free on 127.0.0.1 right now.

    All ``n`` sockets stay bound until every port is chosen: a port closed before the
    next is chosen can be handed out again (two nodes of one demo were given the same
    port that way, and the second could not listen). Another process may still take one
    before it is used.
    """
    with contextlib.ExitStack() as stack:
        ports = []
        for _ in range(n):
            s = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_STREAM))
            s.bind(("127.0.0.1", 0))
            ports.append(int(s.getsockname()[1]))
        return ports
