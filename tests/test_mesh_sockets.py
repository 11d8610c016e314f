"""The default configuration opens sockets to loopback only, and no multicast socket.

Node processes run with the builder's defaults (one listening on ``tcp/127.0.0.1:<port>``,
two connecting to it and meeting each other through gossip) and hold their sessions open
while this test reads the kernel's tables: every socket inode among ``/proc/<pid>/fd``
must be a TCP socket whose both ends are in 127.0.0.0/8 or ::1 (a listener's remote end
is the unspecified address), a Unix socket or a netlink socket. Any UDP or raw socket
fails the test (multicast scouting needs UDP), and the multicast groups of
``/proc/net/igmp`` and ``igmp6`` must not change while the nodes run (Zenoh's scouting
group is 224.0.0.224).
"""

from __future__ import annotations

import ipaddress
import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from meshprobe import ProbeProcess
from sockcheck import (
    TCP_LISTEN,
    ZENOH_SCOUTING_GROUP,
    is_loopback,
    multicast_groups,
    parse_addr,
    tcp_sockets,
    violations,
)

from links.ports import free_loopback_port

pytestmark = pytest.mark.skipif(not Path("/proc/self/net/tcp").exists(), reason="needs Linux /proc")


def test_address_parser_reads_the_kernel_format() -> None:
    assert parse_addr("0100007F:1F90") == (ipaddress.IPv4Address("127.0.0.1"), 8080)
    assert parse_addr("00000000000000000000000001000000:0050") == (
        ipaddress.IPv6Address("::1"),
        80,
    )
    mapped = parse_addr("0000000000000000FFFF00000100007F:0016")[0]
    assert is_loopback(mapped) and mapped.ipv4_mapped == ipaddress.IPv4Address("127.0.0.1")
    assert not is_loopback(parse_addr("0500A8C0:0016")[0])  # 192.168.0.5


@pytest.fixture
def udp_child() -> Iterator[subprocess.Popen[str]]:
    """A child that holds a UDP socket (on loopback) open: the check must catch it."""
    code = (
        "import socket, sys; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); "
        "s.bind(('127.0.0.1', 0)); print('ok', flush=True); sys.stdin.read()"
    )
    child = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "ok"
        yield child
    finally:
        assert child.stdin is not None
        child.stdin.close()
        child.wait(10.0)
        assert child.stdout is not None
        child.stdout.close()


def test_the_check_can_fail(udp_child: subprocess.Popen[str]) -> None:
    problems = violations(udp_child.pid)
    assert len(problems) == 1 and problems[0].startswith("udp socket")
    # and this test process itself, with a TCP listener on loopback, is clean
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        assert violations(os.getpid()) == []


def test_default_configuration_opens_only_loopback_tcp_and_no_multicast() -> None:
    """Three nodes: 1 listens on a known port, 2 and 3 connect to it and find each other
    through gossip, so the check also covers the addresses gossip advertises."""
    before = multicast_groups()
    port = free_loopback_port()
    common = ["peer", "--mission", "sock", "--members", "1,2,3", "--rounds", "3", "--hold"]
    with (
        ProbeProcess([*common, "--id", "1", "--listen", f"tcp/127.0.0.1:{port}"]) as a,
        ProbeProcess([*common, "--id", "2", "--connect", f"tcp/127.0.0.1:{port}"]) as b,
        ProbeProcess([*common, "--id", "3", "--connect", f"tcp/127.0.0.1:{port}"]) as c,
    ):
        nodes = (a, b, c)
        for p in nodes:
            p.event("rounds_done", 60.0)
        # sessions are up and meshed: look at every socket they hold
        listeners = {}
        for p in nodes:
            assert violations(p.pid) == [], p.argv
            tcp = tcp_sockets(p.pid)
            (listen,) = [s for s in tcp if s.state == TCP_LISTEN]  # one listener each
            listeners[p.pid] = listen.local
            # its listener + a session with each of the two others (when 2 and 3 dial each
            # other at the same moment, a second link between them may linger for a while)
            assert len(tcp) >= 3
        # 2 and 3 were told only about 1: their direct session came from gossip
        b_ends = {s.remote for s in tcp_sockets(b.pid)} | {s.local for s in tcp_sockets(b.pid)}
        c_ends = {s.remote for s in tcp_sockets(c.pid)} | {s.local for s in tcp_sockets(c.pid)}
        assert listeners[c.pid] in b_ends or listeners[b.pid] in c_ends
        during = multicast_groups()
        assert not any(ZENOH_SCOUTING_GROUP in g for g in during)
        assert during == before
        for p in nodes:
            p.send("{}")
        for p in nodes:
            rep = p.event("report", 30.0)
            others = {str(i) for i in (1, 2, 3)} - {str(rep["id"])}
            assert rep["heard"] == {o: [0, 1, 2] for o in others}  # and they did talk
