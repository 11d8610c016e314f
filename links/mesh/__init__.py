"""Messaging between planner nodes: key expressions, the wire format, the link model, and
buses (Zenoh peer sessions, or in memory for tests).

Modules, one concept each:

- :mod:`~links.mesh.keys` — key expressions under ``parallax/<mission>``;
- :mod:`~links.mesh.wire` — the versioned, optionally signed envelope and its validation;
- :mod:`~links.mesh.linkmodel` — the deterministic link model and :func:`link_up`;
- :mod:`~links.mesh.inbox` — validation + link model + bounded ring on receipt;
- :mod:`~links.mesh.bus` — the :class:`Bus` interface and :class:`MeshConfig`;
- :mod:`~links.mesh.memory` — :class:`MemoryNetwork` / :class:`MemoryBus`;
- :mod:`~links.mesh.zenoh_bus` — :class:`ZenohBus` and :func:`zenoh_config` (imports
  zenoh; not imported here so the rest works without it);
- :mod:`~links.mesh.errors` — the exception tree rooted at :class:`MeshError`;
- :mod:`~links.mesh.probe` — a small command-line peer used by tests and benchmarks.
"""

from links.mesh.bus import Bus, BusStats, MeshConfig
from links.mesh.errors import (
    MeshClosedError,
    MeshConfigError,
    MeshError,
    MeshTimeoutError,
    Reason,
    WireError,
)
from links.mesh.keys import MissionKeys
from links.mesh.linkmodel import LinkModel, Outage, PerfectLinks, SeededLinkModel, link_up
from links.mesh.memory import MemoryBus, MemoryNetwork
from links.mesh.wire import WIRE_VERSION, Envelope, WireSpec, decode, seal

__all__ = [
    "WIRE_VERSION",
    "Bus",
    "BusStats",
    "Envelope",
    "LinkModel",
    "MemoryBus",
    "MemoryNetwork",
    "MeshClosedError",
    "MeshConfig",
    "MeshConfigError",
    "MeshError",
    "MeshTimeoutError",
    "MissionKeys",
    "Outage",
    "PerfectLinks",
    "Reason",
    "SeededLinkModel",
    "WireError",
    "WireSpec",
    "decode",
    "link_up",
    "seal",
]
