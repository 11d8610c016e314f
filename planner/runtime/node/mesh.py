"""The node's side of the mesh: its configuration, the link model, sending its state.

The node hears only its communication graph's neighbours (their ``state`` and
``status``); the scenario's link model is applied on receipt, so that the rounds' graphs
are the ones the in-process simulation uses. The body of a ``state`` message is
:class:`planner.core.message.StateMessage`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from links.mesh.bus import Bus, MeshConfig
from planner.assemble import Epoch
from planner.core import dsspa, graphs
from planner.core.message import StateMessage
from planner.runtime.node.options import NodeOptions
from planner.runtime.node.proposals import ProposalSeals
from planner.runtime.node.status import NodeStatus
from planner.runtime.rounds import body_size
from planner.scenario import Scenario

LISTENED_KINDS = frozenset({"state", "status"})
"""What a node hears from its neighbours only (the ground station hears every status)."""


class ScheduleLinks:
    """The epoch's link model as the mesh's :class:`~links.mesh.linkmodel.LinkModel`.

    A message from s stamped round t reaches r iff (s, r) is an edge of the epoch's base
    graph and the seeded model delivers it — exactly what the in-process simulation uses.
    """

    def __init__(self, schedule: graphs.Schedule) -> None:
        self.schedule = schedule

    def follow(self, schedule: graphs.Schedule) -> None:
        """Judge from now on by a new epoch's schedule (its graph may have new links)."""
        self.schedule = schedule

    def accepts(self, sender: int, receiver: int, round: int) -> bool:
        schedule = self.schedule
        if sender not in schedule.nodes or receiver not in schedule.nodes:
            return False
        return schedule.delivers(sender, receiver, round)


def mesh_config(
    scenario: Scenario,
    options: NodeOptions,
    links: ScheduleLinks,
    clock: Callable[[], float] = time.monotonic,
) -> MeshConfig:
    """The node's mesh configuration: every UAV a member, its neighbours heard; liveness
    on the node's clock."""
    me = options.node_id
    return MeshConfig(
        mission=scenario.name,
        node_id=me,
        members=frozenset(scenario.uav_ids),
        key=options.key,
        identity=options.identity,
        roster=options.roster,
        link_model=links,
        vector_from=frozenset(links.schedule.neighbours(me)),
        filter_kinds=LISTENED_KINDS,
        clock=clock,
    )


def publish_state(
    bus: Bus,
    status: NodeStatus,
    epoch: Epoch,
    msg: dsspa.Message,
    *,
    final: bool = False,
    seals: ProposalSeals | None = None,
) -> None:
    """Send a round's message in its epoch (its proposal signed, with ``seals``), and
    count it."""
    body = StateMessage(msg, epoch.members, final).to_body()
    if seals is not None:
        body = seals.seal(body, epoch.members)
    env = bus.publish("state", msg.round, body, epoch=epoch.number)
    status.messages_sent += 1
    status.bytes_sent += body_size(env.body)
