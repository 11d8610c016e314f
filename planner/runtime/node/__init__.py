"""The onboard planner node (``parallax node``; see ``docs/node.md``), one room a concern.

- :mod:`.options` — :class:`NodeOptions`, what a node is told besides the scenario;
- :mod:`.service` — :class:`Node`: the asyncio service (task group, life, signals),
  with its parts :mod:`.restart` (starting again) and :mod:`.reporting` (log, systemd
  status, info answer, refusal summaries), the attributes both read in :mod:`.parts`;
- :mod:`.membership` — joining, lost and rejoining members, the epoch's number;
- :mod:`.epoch` — one epoch of DSSPA rounds over the mesh (the round rules are
  :mod:`planner.runtime.rounds`', shared with the simulation); :mod:`.roundreport`
  what a round leaves in the status; :mod:`.ahead` later epochs' messages held;
  :mod:`.proposals` signed proposals;
- :mod:`.rejoin` — the checks of a restarted node: its plan, the formation's;
- :mod:`.mesh` — the node's mesh configuration, link model and state messages;
- :mod:`.vehicle` — the vehicle link: position, home, mission upload;
- :mod:`.status` — :class:`NodeStatus` and its publisher; :mod:`.logs` the log lines;
  :mod:`.systemd` sd_notify;
- :mod:`.localiser`, :mod:`.loop`, :mod:`.announce`, :mod:`.closing` — the closed loop:
  bearings in, the shared estimate, the leader's re-plan announcement checked, re-plan
  epochs;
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
