"""Reading a process's sockets from /proc: which are not loopback TCP (test support).

Shared by the mesh's socket test and the node's: every socket inode among
``/proc/<pid>/fd`` must be a TCP socket whose both ends are in 127.0.0.0/8 or ::1 (a
listener's remote end is the unspecified address), a Unix socket or a netlink socket.
"""

from __future__ import annotations

import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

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


def tcp_sockets(pid: int) -> list[Sock]:
    mine = socket_inodes(pid)
    return [
        s
        for t in ("tcp", "tcp6")
        for s in parse_table(t, Path(f"/proc/{pid}/net/{t}").read_text())
        if s.inode in mine
    ]
