"""What a node does when it starts again: resume its stored plan, adopt the formation's,
or say why it cannot (the checks are :mod:`.rejoin`'s). A part of
:class:`~planner.runtime.node.service.Node`, kept apart to keep each file small."""

from __future__ import annotations

import asyncio
import dataclasses
import logging
from pathlib import Path

from links.mesh.errors import MeshError
from planner.errors import PlannerError
from planner.plan.document import Plan, store_plan
from planner.runtime.node import rejoin
from planner.runtime.node.membership import JOIN_POLL_S, REJOINING, Membership
from planner.runtime.node.parts import NodeParts
from planner.runtime.node.timing import pause

log = logging.getLogger("parallax.node")

REJOIN_BUILD_S = 10.0
"""Time the others may take, beyond the peer and round timeouts, to see a rejoining
node's heartbeat and build the new epoch (a loaded companion computer, 19 UAVs)."""


class Restarts(NodeParts):
    """The restart half of the node: it uses the attributes of
    :class:`.parts.NodeParts` and those named below."""

    plan_path: Path | None
    membership: Membership
    _stop: asyncio.Event

    async def _open_mesh(self) -> object:  # the node's
        raise NotImplementedError

    async def _resume(self) -> bool:
        """A node started again after its commit (:mod:`.rejoin`): its stored plan, if
        it checks out, is announced as committed (the mesh opened first, so that its
        neighbours hear it), and its mission is left alone if the vehicle holds it, else
        uploaded again and verified; True then. False (plan anew, the reason logged)
        without a stored plan that checks out."""
        found, why = rejoin.stored(self.options.state_dir, self.scenario, self.me, self.options.key)
        if found is None:
            if why is not None:
                log.warning("UAV %d: stored plan unusable (%s): planning anew", self.me, why)
            return False
        plan = found.plan
        self._announce(plan, rejoin.plan_path(self.options.state_dir, self.scenario.name, self.me))
        log.info("UAV %d: resuming its stored plan %s", self.me, self.status.plan_digest)
        await self._open_mesh()
        if self.vehicle is None:
            return True
        if found.uploaded:
            check = await self.vehicle.check_mission(plan)
            if check.matches:
                log.info(
                    "UAV %d: the vehicle holds the stored plan's mission (%d items): "
                    "leaving it alone",
                    self.me,
                    len(check.items),
                )
                self.status.verified, self.status.phase = True, "verified"
                return True
            why = "; ".join(check.differences[:3])
            log.info("UAV %d: the vehicle's mission differs (%s): uploading again", self.me, why)
        else:
            log.info("UAV %d: its mission upload never finished: uploading again", self.me)
        await self._upload(plan)
        return True

    def _announce(self, plan: Plan, path: Path) -> None:
        """Take ``plan`` as this node's committed plan (stored at ``path``)."""
        c = plan.commit
        assert c is not None and plan.x is not None
        self.plan, self.plan_path = plan, path
        st = self.status
        st.committed = st.converged = True
        st.x = list(plan.x)
        st.epoch, st.members, st.plan_digest = c.epoch, list(c.members), c.plan_digest
        st.phase = "committed"

    async def _rejoin(self, formation: rejoin.Formation) -> bool:
        """Started again while the formation plans or after it committed: be taken back
        into a new epoch (True: plan on), or adopt the majority's committed plan (asked of
        one of its holders; False), or say why not.

        Raises:
            RejoinError: it cannot rejoin (exit status 3).
        """
        assert self.bus is not None
        if formation.kind != "committed":
            return await self._rejoin_epoch(formation)
        for holder in formation.holders:
            try:
                info = await asyncio.to_thread(self.bus.get_info, holder, 2.0)
            except MeshError:
                continue
            plan = rejoin.adopt(info, formation, self.scenario, self.me)
            assert plan.commit is not None
            plan = dataclasses.replace(
                plan, commit=dataclasses.replace(plan.commit, committed_by=self.me)
            )
            path = store_plan(self.options.state_dir, self.scenario.name, self.me, plan)
            self._session(plan, uploaded=False)
            self._announce(plan, path)
            log.info("UAV %d: adopted the formation's committed plan %s", self.me, formation.digest)
            if self.vehicle is not None:
                await self._upload(plan)
            return False
        raise rejoin.RejoinError(
            f"the formation committed plan {formation.digest}, but no member sent it"
        )

    async def _rejoin_epoch(self, formation: rejoin.Formation) -> bool:
        """Say it rejoins (its heartbeat's phase) until a majority of the others plan a
        new epoch with it; take that epoch (True), or False if stopped first.

        Raises:
            RejoinError: no majority took it back within the peer and round timeouts
                (and :data:`REJOIN_BUILD_S`).
        """
        assert self.bus is not None
        self.status.phase = REJOINING
        log.info(
            "UAV %d: started again while its formation plans (epoch %d): rejoining",
            self.me,
            formation.epoch,
        )
        wait = self.options.peer_timeout_s + self.options.round_timeout_s + REJOIN_BUILD_S
        deadline = self._clock() + wait
        while not self._stop.is_set():
            beats = self.bus.latest("beat")
            found = rejoin.taken_back(beats, self.scenario, self.me, formation.epoch)
            if found is not None:
                number, members = found
                self.membership.adopt(members, number)
                log.info("UAV %d: taken back into epoch %d with %s", self.me, number, members)
                return True
            if self._clock() > deadline:
                raise rejoin.RejoinError(rejoin.busy_message(self.me, formation, wait))
            await pause(self._stop, JOIN_POLL_S)
        return False

    def _session(self, plan: Plan, *, uploaded: bool) -> None:
        assert plan.commit is not None
        rejoin.write_session(
            self.options.state_dir,
            self.scenario.name,
            self.me,
            self.options.key,
            plan.commit.plan_digest,
            uploaded,
        )

    async def _upload(self, plan: Plan) -> int:
        """Upload this UAV's mission of ``plan`` and verify it (phases uploading, verified);
        the number of items verified (0: not uploaded, the node is stopping)."""
        assert self.vehicle is not None
        if self._stop.is_set():
            return 0
        self.status.phase = "uploading"
        try:
            items = await self.vehicle.upload(plan)
        except PlannerError:
            self.status.verified = False
            raise
        self._session(plan, uploaded=True)
        self.status.verified = True
        self.status.phase = "verified"
        log.info("UAV %d: %d mission items uploaded and verified", self.me, items)
        return items
