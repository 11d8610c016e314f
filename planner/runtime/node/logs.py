"""The node's log lines: for a terminal, for journald, or as JSON lines.

- ``text``: ``2025-01-01 12:00:00,000 uav4 INFO UAV 4: …`` (a terminal or a file);
- ``journal``: ``<6>uav4 INFO UAV 4: …``: no timestamp (journald adds its own) and the
  syslog priority as the ``<N>`` prefix journald reads from a service's stderr;
- ``json``: one object a line, ``{"time": …, "level": …, "uav": 4, "logger": …,
  "message": …}`` (and ``"error"`` with the exception, on one line), for collectors;
- ``auto`` (the default): ``journal`` when stderr is journald's stream (systemd sets
  ``$JOURNAL_STREAM`` to its device and inode), else ``text``.

:func:`listening_endpoints` reads the process's listening TCP sockets from ``/proc``
(Linux), so that the node can log where it really listens when it was told port 0.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from collections.abc import Mapping
from pathlib import Path

LOG_FORMATS = ("auto", "text", "journal", "json")
_SYSLOG_PRIORITY = {
    logging.CRITICAL: 2,
    logging.ERROR: 3,
    logging.WARNING: 4,
    logging.INFO: 6,
    logging.DEBUG: 7,
}


def journal_stream(environ: Mapping[str, str] | None = None, stream: object = None) -> bool:
    """True when ``stream`` (stderr) is the journald stream named by ``$JOURNAL_STREAM``."""
    env = os.environ if environ is None else environ
    value = env.get("JOURNAL_STREAM", "")
    dev, sep, ino = value.partition(":")
    if not sep:
        return False
    try:
        st = os.fstat((stream or sys.stderr).fileno())  # type: ignore[attr-defined]
    except (OSError, ValueError, AttributeError):
        return False
    return f"{st.st_dev}" == dev and f"{st.st_ino}" == ino


class JournalFormatter(logging.Formatter):
    """``<priority>uavN LEVEL message`` without a timestamp."""

    def __init__(self, node_id: int) -> None:
        super().__init__(f"uav{node_id} %(levelname)s %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        prefix = f"<{_SYSLOG_PRIORITY.get(record.levelno, 6)}>"
        return prefix + super().format(record).replace("\n", "\n" + prefix)


class JsonFormatter(logging.Formatter):
    """One JSON object a line."""

    def __init__(self, node_id: int) -> None:
        super().__init__()
        self.node_id = node_id

    def format(self, record: logging.LogRecord) -> str:
        doc = {
            "time": round(record.created, 3),
            "level": record.levelname,
            "uav": self.node_id,
            "logger": record.name,
            "message": record.getMessage(),
        }
        if record.exc_info:
            doc["error"] = self.formatException(record.exc_info)
        return json.dumps(doc, ensure_ascii=False)


def configure_logging(node_id: int, level: str = "INFO", fmt: str = "auto") -> str:
    """Set up the root logger on stderr in format ``fmt``; returns the format used."""
    if fmt not in LOG_FORMATS:
        raise ValueError(f"log format {fmt!r} is not one of {', '.join(LOG_FORMATS)}")
    if fmt == "auto":
        fmt = "journal" if journal_stream() else "text"
    handler = logging.StreamHandler(sys.stderr)
    if fmt == "journal":
        handler.setFormatter(JournalFormatter(node_id))
    elif fmt == "json":
        handler.setFormatter(JsonFormatter(node_id))
    else:
        handler.setFormatter(
            logging.Formatter(f"%(asctime)s uav{node_id} %(levelname)s %(message)s")
        )
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(getattr(logging, level))
    return fmt


def listening_endpoints(pid: int | str = "self") -> list[str]:
    """The process's listening TCP sockets as Zenoh-style endpoints (``tcp/IP:PORT``),
    from ``/proc`` (empty where it is not available)."""
    proc = Path(f"/proc/{pid}")
    inodes = set()
    try:
        fds = list((proc / "fd").iterdir())
    except OSError:
        return []
    for fd in fds:
        try:
            target = os.readlink(fd)
        except OSError:  # closed meanwhile (the listing's own descriptor)
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for table in ("tcp", "tcp6"):
        try:
            lines = (proc / "net" / table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if len(f) > 9 and f[3] == "0A" and f[9] in inodes:
                out.append(f"tcp/{_address(f[1])}")
    return sorted(set(out))


def _address(text: str) -> str:
    """``0100007F:1F90`` → ``127.0.0.1:8080`` (IPv6 in brackets)."""
    import ipaddress

    host, port = text.split(":")
    raw = bytes.fromhex(host)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
    if len(raw) == 4:
        return f"{ipaddress.IPv4Address(words)}:{int(port, 16)}"
    return f"[{ipaddress.IPv6Address(words)}]:{int(port, 16)}"
