"""What one DSSPA round of an epoch leaves in the node's status, and what the node reads
from its neighbours' statuses and from a run out of rounds (for
:class:`~planner.runtime.node.epoch.EpochRunner`)."""

from __future__ import annotations

import logging
from collections.abc import Iterable
from typing import Any

from planner.assemble import Epoch
from planner.core import dsspa
from planner.plan.document import plan_digest
from planner.runtime.node.status import FINISHED_PHASES, NodeStatus
from planner.runtime.rounds import RoundBook

log = logging.getLogger("parallax.node")


def record_round(
    me: int,
    st: NodeStatus,
    epoch: Epoch,
    state: dsspa.NodeState,
    t: int,
    rejected: dict[str, int],
) -> None:
    """Round ``t``'s figures into the status; the commit, once, when it happens."""
    st.round = t
    st.local_cost = state.local_cost
    st.disagreement = state.disagreement
    st.converged = state.converged
    st.record_round()
    st.rejected = rejected
    committed = state.agreement.committed
    if committed is not None and not st.committed:
        st.committed = True
        st.commit_round = state.agreement.commit_round
        st.timeouts_to_commit = st.timeouts
        st.plan_digest = plan_digest(committed.plan)
        st.x = [float(v) for v in committed.x()]
        st.gdop_m = epoch.problem.gdop_m(committed.x())
        log.info(
            "UAV %d: committed plan %s at round %d (GDOP %.3f m)",
            me,
            st.plan_digest,
            t,
            st.gdop_m,
        )
    if t % 25 == 0:
        log.debug(
            "UAV %d: round %d cost %.6g dis %.3g", me, t, state.local_cost, state.disagreement
        )


def no_commit_message(neighbours: Iterable[int], heard_at: dict[int, int], epoch: Epoch) -> str:
    """Why an epoch ran out of rounds: the neighbours whose messages were not used in the
    last window (``heard_at``: neighbour -> last round one of its messages was used) are
    the ones the graph cut this node off from."""
    window, last = epoch.schedule.window, epoch.max_rounds - 1
    silent = sorted(j for j in neighbours if last - heard_at.get(j, -1) > window)
    cut = f"; neighbours {silent} not heard in the last {window} rounds" if silent else ""
    return f"no committed plan after {epoch.max_rounds} rounds{cut}"


def note_status(book: RoundBook, sender: int, body: dict[str, Any], epoch: Epoch) -> None:
    """A neighbour's status of this epoch (its number and members) tells whether it
    committed or left its rounds (a status of the plan before a re-plan does not)."""
    if body.get("epoch") == epoch.number and body.get("members") == list(epoch.members):
        book.note_status(
            sender,
            committed=bool(body.get("committed")),
            finished=body.get("phase") in FINISHED_PHASES,
        )
