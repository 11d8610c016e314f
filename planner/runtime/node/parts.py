"""What the parts of :class:`~planner.runtime.node.service.Node` kept in files of their own
(:mod:`.restart`, :mod:`.reporting`) use of the node: the attributes its constructor sets."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from links.mesh.bus import Bus
    from planner.plan.document import Plan
    from planner.runtime.node.options import NodeOptions
    from planner.runtime.node.status import NodeStatus
    from planner.runtime.node.vehicle import VehicleAdapter
    from planner.scenario import Scenario


class NodeParts:
    """The node's attributes that every part of it reads (set by ``Node.__init__``)."""

    me: int
    scenario: Scenario
    options: NodeOptions
    status: NodeStatus
    bus: Bus | None
    vehicle: VehicleAdapter | None
    plan: Plan | None
    _clock: Callable[[], float]
