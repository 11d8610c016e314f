"""The node as an asyncio service: its life, its task group, signals, and closing.

One task group holds the planner's life (vehicle, join, epochs, store, upload), the
status publisher, the signal watcher and the systemd watchdog; the node then keeps
reporting until it is stopped (SIGINT, SIGTERM or :meth:`Node.request_stop`). The
transports come from factories, so the same node runs over Zenoh and MAVLink in the
field, and in one process over the memory mesh in tests. Under systemd
(:mod:`.systemd`) it notifies ``READY=1`` once its mesh is open (its endpoints logged),
its phase as ``STATUS=``, and ``STOPPING=1`` when it stops.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from links.mesh.bus import Bus, MeshConfig
from links.mesh.errors import MeshError
from planner.assemble import Epoch, build_epoch, build_schedule
from planner.errors import PlannerError, ScenarioError
from planner.plan.document import Commit, Plan, build_plan, plan_digest, store_plan
from planner.runtime.node.epoch import EpochRunner, Outcome
from planner.runtime.node.membership import Membership, join
from planner.runtime.node.mesh import ScheduleLinks, mesh_config
from planner.runtime.node.options import NodeOptions
from planner.runtime.node.rejoin import Formation, RejoinError, judge_beats
from planner.runtime.node.reporting import Reporting
from planner.runtime.node.restart import Restarts
from planner.runtime.node.status import NodeStatus, StatusPublisher
from planner.runtime.node.systemd import Notifier
from planner.runtime.node.vehicle import VehicleAdapter, follow_position, start_positions
from planner.scenario import Scenario

log = logging.getLogger("parallax.node")

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
"""Bad input (scenario, configuration, option): set by the command line."""
EXIT_CANNOT_REJOIN = 3
"""A restarted node that cannot rejoin its formation (it re-planned or committed without
it); a service manager should not restart it (systemd: ``RestartPreventExitStatus=3``)."""


class Node(Restarts, Reporting):
    """One UAV's planner: owns the bus, the vehicle link and the planning state.

    Args:
        scenario: the whole formation's scenario.
        options: this node's options.
        bus_factory: opens the mesh (a Zenoh session, or a ``MemoryNetwork.attach``).
        vehicle_factory: opens the vehicle link; None plans without a vehicle.
        clock: the running event loop's clock (its timers bound every wait).
        signals: stop on SIGINT and SIGTERM (off for nodes sharing a process).
        notifier: the systemd notifier (default: from ``$NOTIFY_SOCKET``, a no-op
            without it).
        wall: the formation's common clock, that bearings are stamped with (default
            ``time.time``; the closed loop only).
    """

    def __init__(
        self,
        scenario: Scenario,
        options: NodeOptions,
        *,
        bus_factory: Callable[[MeshConfig], Bus],
        vehicle_factory: Callable[[], Any] | None = None,
        clock: Callable[[], float] = time.monotonic,
        signals: bool = True,
        notifier: Notifier | None = None,
        wall: Callable[[], float] | None = None,
    ) -> None:
        if options.node_id not in scenario.uav_ids:
            raise ScenarioError("--id", f"UAV {options.node_id} is not in the scenario")
        self.scenario = scenario
        self.options = options
        self.me = options.node_id
        self._bus_factory = bus_factory
        self._clock = clock
        self._signals = signals
        self.status = NodeStatus(started_s=clock(), members=sorted(scenario.uav_ids))
        self.membership = Membership(self.me, scenario.uav_ids)
        self.vehicle = (
            None if vehicle_factory is None else VehicleAdapter(vehicle_factory, options, scenario)
        )
        self.bus: Bus | None = None
        self.runner: EpochRunner | None = None
        self.plan_path: Path | None = None
        self.plan: Plan | None = None
        self._stop = asyncio.Event()
        self._publisher = StatusPublisher(self.status, options.status_period_s)
        self._rejects_logged: dict[str, int] = {}
        self._rejects_logged_at = -math.inf
        self._start_enu: list[float] | None = None
        self._ready: Epoch | None = None  # epoch 0, built while the others join
        self.notifier = notifier if notifier is not None else Notifier()
        self._notified_phase = ""
        self._cannot_rejoin = False
        self._wall = time.time if wall is None else wall
        self.localiser: Any = None  # .localiser.Localiser with [localisation]
        self.loop: Any = None  # .loop.ClosedLoop with [localisation]

    # -- public --------------------------------------------------------------------

    def request_stop(self) -> None:
        """Stop the node, as SIGINT or SIGTERM do."""
        self._stop.set()

    @property
    def vehicle_expected(self) -> bool:
        return self.vehicle is not None

    async def run(self) -> int:
        """The node's whole life; returns the process exit status."""
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._watch_signals())
                tg.create_task(self.notifier.watchdog(self._stop))
                main = tg.create_task(self._life())
                tg.create_task(self._publisher.run(self._refresh_status, self._info, self._stop))
                tg.create_task(
                    follow_position(
                        self.vehicle,
                        lambda: bool(self.status.verified),
                        self._stop,
                        self.options.status_period_s,
                    )
                )
                await main
                if self.status.error is None:
                    await self._stop.wait()  # keep reporting status until told to stop
                self._stop.set()
        finally:
            self.notifier.stopping(f"stopping ({self.status.phase})")
            await self._close()
            self.notifier.close()
        ok = self.status.error is None and self.status.committed
        if self.vehicle_expected:
            ok = ok and bool(self.status.verified)
        if self._cannot_rejoin:
            return EXIT_CANNOT_REJOIN
        return EXIT_OK if ok else EXIT_FAILED

    # -- life ----------------------------------------------------------------------

    async def _life(self) -> None:
        try:
            await self._life_steps()
        except (PlannerError, MeshError) as exc:
            self._cannot_rejoin = isinstance(exc, RejoinError)
            self._fail(str(exc))
        except Exception as exc:  # a bug: report it, keep the process alive for status
            log.exception("node %d failed", self.me)
            self._fail(f"{type(exc).__name__}: {exc}")

    def _fail(self, message: str) -> None:
        log.error("UAV %d: %s", self.me, message)
        self.status.error = message
        self.status.phase = "failed"

    async def _life_steps(self) -> None:
        own_position = await self._connect_vehicle()
        if await self._resume():
            return
        if self.options.position_source == "vehicle":
            if own_position is None:
                raise PlannerError("position_source is 'vehicle' but no vehicle is configured")
            self._start_enu = [float(v) for v in own_position]
        if self._start_enu is None:  # the first epoch needs no peer: build it before joining
            self._ready = self._build_epoch(None)
        if not await self._join():
            return
        current = None
        if self._start_enu is not None:
            assert self.bus is not None
            current = await start_positions(
                self.bus,
                self.me,
                self._start_enu,
                set(self.scenario.uav_ids) - {self.me},
                timeout_s=self.options.join_timeout_s,
                clock=self._clock,
                stop=self._stop,
            )
        epoch = await self._plan(current)
        if epoch is not None:
            await self._commit_and_upload(epoch)
        if epoch is not None and self.loop is not None and self.plan is not None:
            self.loop.start_from(self.plan)
            await self.loop.run(self._stop)

    async def _connect_vehicle(self) -> np.ndarray | None:
        if self.vehicle is None:
            return None
        self.status.phase = "connecting"
        return await self.vehicle.connect()

    async def _open_mesh(self) -> tuple[MeshConfig, ScheduleLinks]:
        schedule = build_schedule(
            self.scenario, seed=self.options.seed, drop_probability=self.options.link_loss
        )
        links = ScheduleLinks(schedule)
        config = mesh_config(self.scenario, self.options, links, self._clock)
        self.bus = bus = await asyncio.to_thread(self._bus_factory, config)
        bus.set_info(self._info())
        self._log_endpoints()
        others = len(config.members) - 1
        joining = self.status.phase == "joining"
        waiting = f"joining: waiting for {others} members"
        self.notifier.ready(waiting if joining else self.status.phase)
        return config, links

    async def _join(self) -> bool:
        """Open the mesh and wait for every member; False if stopped first."""
        self.status.phase = "joining"
        config, links = await self._open_mesh()
        bus = self.bus
        assert bus is not None
        self.runner = EpochRunner(
            bus,
            self.options,
            self.status,
            self.membership,
            links,
            clock=self._clock,
            stop=self._stop,
        )
        if self.scenario.localisation is not None:
            self._start_loop(bus, links)
        peers = config.members - {self.me}
        seen: list[Formation] = []

        def restarted() -> bool:  # a majority is past joining: this node started again
            f = judge_beats(bus.latest("beat"), self.scenario, self.me)
            seen[:] = [f] if f.kind != "fresh" else []
            return bool(seen)

        timeout = self.options.join_timeout_s
        if not await join(bus, peers, timeout, self._clock, self._stop, interrupt=restarted):
            if seen and await self._rejoin(seen[0]):  # taken back into a new epoch
                self.status.joined_s = self._clock()
                return True
            return False
        self.status.joined_s = self._clock()
        log.info("UAV %d: all %d members joined", self.me, len(config.members))
        return True

    async def _plan(self, current: dict[int, np.ndarray] | None) -> Epoch | None:
        """Run epochs until one commits; None if stopped first.

        Raises:
            PlannerError: this node was left out, or an epoch ran out of rounds.
        """
        assert self.runner is not None
        while not self._stop.is_set():
            # built off the loop: heartbeats go on meanwhile
            epoch, self._ready = await asyncio.to_thread(self._build_epoch, current), None
            outcome = await self.runner.run(epoch)
            if outcome is Outcome.COMMITTED:
                return epoch
            if outcome is Outcome.STOPPED:
                return None
            if outcome is Outcome.EXCLUDED:
                raise PlannerError(f"UAV {self.me} was left out of the formation by its peers")
        return None

    def _build_epoch(self, current: dict[int, np.ndarray] | None) -> Epoch:
        """The epoch of the current members (the one built before joining if it is that)."""
        ready, m = self._ready, self.membership
        if ready is not None and (ready.members, ready.number) == (m.members, m.epoch_number):
            return ready
        return build_epoch(
            self.scenario, m.members, m.epoch_number, self.options.overrides, current_by_id=current
        )

    async def _commit_and_upload(self, epoch: Epoch) -> None:
        """Store the epoch's committed plan and upload it; nothing if the node is
        stopping or the epoch is not the current one (a SIGTERM never stores or uploads
        the plan of an abandoned epoch)."""
        runner = self.runner
        state = None if runner is None else runner.commit_state
        committed = None if state is None else state.agreement.committed
        if (
            self._stop.is_set()
            or committed is None
            or epoch.number != self.membership.epoch_number
            or epoch.members != self.membership.members
        ):
            log.info("UAV %d: stopping; no plan stored", self.me)
            return
        plan = build_plan(
            epoch.problem,
            committed.x(),
            epoch.scenario.origin,
            epoch.scenario.layer_axis,
            converged=True,
            rounds=self.status.commit_round + 1,
            disagreement=0.0,
            commit=Commit(epoch.members, epoch.number, self.me, plan_digest(committed.plan)),
        )
        self.plan = plan
        self.plan_path = store_plan(self.options.state_dir, self.scenario.name, self.me, plan)
        self._session(plan, uploaded=False)
        log.info("UAV %d: plan stored in %s", self.me, self.plan_path)
        if self.vehicle is None:
            self.status.phase = "committed"
            return
        await self._upload(plan)
        if self.status.verified:
            await self._start_mission()

    # -- the closed loop (docs/localisation.md) ------------------------------------------

    def _start_loop(self, bus: Bus, links: ScheduleLinks) -> None:
        from planner.runtime.node.closing import attach_loop

        attach_loop(self, bus, links)

    async def _start_mission(self) -> None:
        if not self.options.start_missions:
            return
        from planner.runtime.node.closing import start_mission

        await start_mission(self)

    # -- reporting -------------------------------------------------------------------

    # -- signals and closing -----------------------------------------------------------

    async def _watch_signals(self) -> None:
        loop = asyncio.get_running_loop()
        installed = []
        for sig in (signal.SIGINT, signal.SIGTERM) if self._signals else ():
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.add_signal_handler(sig, self._stop.set)
                installed.append(sig)
        try:
            await self._stop.wait()
            log.info("UAV %d: stopping", self.me)
        finally:
            for sig in installed:
                loop.remove_signal_handler(sig)

    async def _close(self) -> None:
        if self.bus is not None:
            await asyncio.to_thread(self.bus.close)
        if self.vehicle is not None:
            await self.vehicle.close()
