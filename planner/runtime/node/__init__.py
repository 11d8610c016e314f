"""The onboard planner node (``parallax node``; see ``docs/node.md``), one room a concern.

- :mod:`.options` — :class:`NodeOptions`, what a node is told besides the scenario;
- :mod:`.service` — :class:`Node`: the asyncio service (task group, life, signals);
- :mod:`.membership` — joining, lost members, following a smaller epoch;
- :mod:`.epoch` — one epoch of DSSPA rounds over the mesh
  (the round rules are :mod:`planner.runtime.rounds`', shared with the simulation);
- :mod:`.mesh` — the node's mesh configuration, link model and state messages;
- :mod:`.vehicle` — the vehicle link: position, home, mission upload;
- :mod:`.status` — :class:`NodeStatus` and its publisher;
- :mod:`.timing` — the waits, on the event loop's clock.
"""

from planner.runtime.node.options import NodeOptions
from planner.runtime.node.service import EXIT_FAILED, EXIT_OK, Node
from planner.runtime.node.status import NodeStatus

__all__ = [
    "EXIT_FAILED",
    "EXIT_OK",
    "Node",
    "NodeOptions",
    "NodeStatus",
]
