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
from dataclasses import dataclass
from pathlib import Path

import pytest

from links.mesh.probe import ProbeProcess, free_loopback_port

pytestmark = pytest.mark.skipif(not Path("/proc/self/net/tcp").exists(), reason="needs Linux /proc")

TCP_LISTEN = "0A"
ZENOH_SCOUTING_GROUP = "E00000E0"  # 224.0.0.224 as /proc/net/igmp prints it


@dataclass(frozen=True)
class Sock:
    table: str  # tcp, tcp6, udp, udp6, raw, raw6
    local: tuple[ipaddress.IPv4Address | ipaddress.IPv6Address, int]
    remote: tuple[ipaddress.IPv4Address | ipaddress.IPv6Address, int]
    state: str
    inode: int


def parse_addr(text: str) -> tuple[ipaddress.IPv4Address | ipaddress.IPv6Address, int]:
    """``0100007F:1F90`` → (127.0.0.1, 8080); IPv6 is four little-endian 32-bit words."""
    host, port = text.split(":")
    raw = bytes.fromhex(host)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
    addr = ipaddress.IPv4Address(words) if len(raw) == 4 else ipaddress.IPv6Address(words)
    return addr, int(port, 16)


def parse_table(table: str, text: str) -> list[Sock]:
    out = []
    for line in text.splitlines()[1:]:
        f = line.split()
        if len(f) < 10:
            continue
        out.append(Sock(table, parse_addr(f[1]), parse_addr(f[2]), f[3], int(f[9])))
    return out


def socket_inodes(pid: int) -> set[int]:
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[8:-1]))
    return inodes


def other_inodes(pid: int, table: str, column: int) -> set[int]:
    path = Path(f"/proc/{pid}/net/{table}")
    if not path.exists():
        return set()
    lines = path.read_text().splitlines()[1:]
    return {int(line.split()[column]) for line in lines if len(line.split()) > column}


def is_loopback(addr: ipaddress.IPv4Address | ipaddress.IPv6Address) -> bool:
    if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
        addr = addr.ipv4_mapped
    return addr.is_loopback


def violations(pid: int) -> list[str]:
    """What is wrong with the sockets of ``pid`` (empty: loopback TCP, Unix, netlink)."""
    inet: dict[int, Sock] = {}
    for table in ("tcp", "tcp6", "udp", "udp6", "raw", "raw6"):
        path = Path(f"/proc/{pid}/net/{table}")
        if path.exists():
            for s in parse_table(table, path.read_text()):
                inet[s.inode] = s
    unix = other_inodes(pid, "unix", 6)
    netlink = other_inodes(pid, "netlink", 9)
    problems = []
    for inode in sorted(socket_inodes(pid)):
        s = inet.get(inode)
        if s is None:
            if inode not in unix and inode not in netlink:
                problems.append(f"socket {inode} is of an unknown family")
            continue
        if not s.table.startswith("tcp"):
            problems.append(f"{s.table} socket {s.local} → {s.remote}")
            continue
        if not is_loopback(s.local[0]):
            problems.append(f"tcp socket bound to {s.local}")
        listening = s.state == TCP_LISTEN and s.remote[0].is_unspecified
        if not listening and not is_loopback(s.remote[0]):
            problems.append(f"tcp socket connected to {s.remote}")
    return problems


def multicast_groups() -> set[str]:
    groups = set()
    for name in ("/proc/net/igmp", "/proc/net/igmp6"):
        path = Path(name)
        if path.exists():
            groups |= {" ".join(line.split()[:3]) for line in path.read_text().splitlines()}
    return groups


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


def tcp_sockets(pid: int) -> list[Sock]:
    mine = socket_inodes(pid)
    return [
        s
        for t in ("tcp", "tcp6")
        for s in parse_table(t, Path(f"/proc/{pid}/net/{t}").read_text())
        if s.inode in mine
    ]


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
