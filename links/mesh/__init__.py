"""Messaging between planner nodes: key expressions, the wire format, the link model, and
buses (Zenoh peer sessions, or in memory for tests).

Modules, one concept each:

- :mod:`~links.mesh.keys` — key expressions under ``parallax/<mission>``;
- :mod:`~links.mesh.wire` — the binary header, tag and signature, checked before the body;
- :mod:`~links.mesh.body` — bodies: a JSON skeleton and a float64 block, decoded flat;
- :mod:`~links.mesh.identity` — per-member Ed25519 identities and the roster;
- :mod:`~links.mesh.endpoints` — endpoint strings (loopback or not), without Zenoh;
- :mod:`~links.mesh.linkmodel` — the ``LinkModel`` interface applied on receipt;
- :mod:`~links.mesh.inbox` — validation + link model + bounded ring on receipt;
- :mod:`~links.mesh.bus` — the ``Bus`` interface and ``MeshConfig``;
- :mod:`~links.mesh.memory` — ``MemoryNetwork`` / ``MemoryBus``;
- :mod:`~links.mesh.zenoh_bus` — ``ZenohBus`` and ``zenoh_config`` (imports zenoh);
- :mod:`~links.mesh.errors` — the exception tree rooted at ``MeshError``;

Nothing is imported here; import names from their modules (only ``zenoh_bus`` loads
Zenoh).
"""
