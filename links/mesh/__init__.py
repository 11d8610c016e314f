"""Messaging between planner nodes: key expressions, the wire format, the link model, and
buses (Zenoh peer sessions, or in memory for tests).

Modules, one concept each:

- :mod:`~links.mesh.keys` — key expressions under ``parallax/<mission>``;
- :mod:`~links.mesh.wire` — the versioned, optionally signed envelope and its validation;
- :mod:`~links.mesh.linkmodel` — the deterministic link model and ``link_up``;
- :mod:`~links.mesh.inbox` — validation + link model + bounded ring on receipt;
- :mod:`~links.mesh.bus` — the ``Bus`` interface and ``MeshConfig``;
- :mod:`~links.mesh.memory` — ``MemoryNetwork`` / ``MemoryBus``;
- :mod:`~links.mesh.zenoh_bus` — ``ZenohBus`` and ``zenoh_config`` (imports zenoh);
- :mod:`~links.mesh.errors` — the exception tree rooted at ``MeshError``;
- :mod:`~links.mesh.probe` — a small command-line peer used by tests and benchmarks.

Nothing is imported here, so ``from links.mesh import linkmodel`` (the planner's pure
simulation does that) loads only the standard library's ``hashlib``; import names from
their modules.
"""
