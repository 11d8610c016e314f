"""A formation of planner nodes in this process: one memory mesh, one virtual clock.

Every node is a real :class:`~planner.runtime.node.Node` (the code ``parallax node``
runs) whose bus is a :class:`~links.mesh.memory.MemoryBus` on one shared
:class:`~links.mesh.memory.MemoryNetwork` (the same wire bytes and validation as over
Zenoh; zero delay, so delivery happens inside ``publish``) and whose clock is the
:class:`~vtime.VirtualTimeLoop`'s. Timeouts and pacing cost no wall time and a run is
deterministic::

    form = Formation(scenario, tmp_path, objective="crlb", link_loss=0.3)
    form.run(until=lambda f: f.all_phase("committed"))
    form.plan(4)["x"], form.status(4).rejected, form.exit_codes[4]

``script`` (a coroutine function taking the formation) runs beside the nodes: it waits
with :meth:`Formation.until` and acts (kill a node, inject bytes into the mesh).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Awaitable, Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from vtime import VirtualTimeLoop

from links.mavlink.mock.autopilot import MockAutopilot
from links.mavlink.mock.config import Faults, MockConfig, Persona
from links.mavlink.mock.memory import ManualClock, MemoryVehicle
from links.mesh.memory import MemoryNetwork
from planner.assemble import Overrides, build_epoch
from planner.core.frames import enu_to_geodetic
from planner.runtime.node import Node, NodeOptions
from planner.runtime.node.status import NodeStatus
from planner.runtime.simulate import SimulationResult, simulate
from planner.scenario import Scenario

LIMIT_S = 3600.0
"""Virtual seconds after which a run that has not reached its condition fails."""
POLL_S = 0.01
"""Virtual seconds between two looks at a condition."""


class Formation:
    """Nodes of ``scenario`` (every UAV, or ``ids``) with the options given.

    Args:
        scenario: the formation's scenario.
        workdir: the state directory is ``workdir / "state"``.
        ids: the UAVs that run a node (default: every UAV of the scenario).
        per_node: ``{uid: {option: value}}`` overrides for single nodes.
        vehicles: ``{uid: MockConfig}``: those nodes fly an in-memory mock vehicle
            (:class:`~links.mavlink.mock.memory.MemoryVehicle`, real MAVLink frames,
            virtual time of its own), reachable afterwards as ``self.vehicles[uid]``.
        vehicles_of: an earlier formation whose mock vehicles (and their clocks) these
            nodes connect to instead: the same vehicles, still holding their missions
            (a node restarted).
        **options: :class:`NodeOptions` fields for every node.
    """

    def __init__(
        self,
        scenario: Scenario,
        workdir: Path,
        *,
        ids: Iterable[int] | None = None,
        per_node: dict[int, dict[str, Any]] | None = None,
        vehicles: dict[int, MockConfig] | None = None,
        vehicles_of: Formation | None = None,
        **options: Any,
    ) -> None:
        self.scenario = scenario
        self.state_dir = workdir / "state"
        self.ids = tuple(sorted(scenario.uav_ids if ids is None else ids))
        self.per_node = per_node or {}
        self.mocks = {uid: MockAutopilot(cfg) for uid, cfg in (vehicles or {}).items()}
        self.clocks = {uid: ManualClock() for uid in self.mocks}
        if vehicles_of is not None:
            self.mocks, self.clocks = vehicles_of.mocks, vehicles_of.clocks
        self.vehicles: dict[int, MemoryVehicle] = {}
        self.options = {"round_timeout_s": 5.0, "join_timeout_s": 30.0, **options}
        self.network: MemoryNetwork | None = None
        self.loop: VirtualTimeLoop | None = None
        self.nodes: dict[int, Node] = {}
        self.exit_codes: dict[int, int | None] = {}
        self._tasks: dict[int, asyncio.Task[None]] = {}

    # -- running ---------------------------------------------------------------------

    def run(
        self,
        until: Callable[[Formation], bool],
        script: Callable[[Formation], Awaitable[None]] | None = None,
        *,
        limit_s: float = LIMIT_S,
    ) -> None:
        """Run the nodes until ``until(self)``, then stop them all and wait for them."""
        network = self.network = MemoryNetwork()
        try:
            with asyncio.Runner(loop_factory=VirtualTimeLoop) as runner:
                self.loop = runner.get_loop()  # type: ignore[assignment]
                runner.run(self._main(until, script, limit_s))
        finally:
            network.close()

    async def _main(
        self,
        until: Callable[[Formation], bool],
        script: Callable[[Formation], Awaitable[None]] | None,
        limit_s: float,
    ) -> None:
        assert self.loop is not None and self.network is not None
        for uid in self.ids:
            self.nodes[uid] = self._node(uid)
        async with asyncio.TaskGroup() as tg:
            self._tg = tg
            for uid, node in self.nodes.items():
                self._tasks[uid] = tg.create_task(self._life(uid, node))
            if script is not None:
                tg.create_task(script(self))
            try:
                await self.until(until, limit_s=limit_s)
            finally:
                for node in self.nodes.values():
                    node.request_stop()

    def _node(self, uid: int) -> Node:
        assert self.loop is not None and self.network is not None
        opts = {**self.options, **self.per_node.get(uid, {})}
        options = NodeOptions(node_id=uid, state_dir=self.state_dir, **opts)
        return Node(
            self.scenario,
            options,
            bus_factory=self.network.attach,
            vehicle_factory=self._vehicle_factory(uid),
            clock=self.loop.time,
            signals=False,
            wall=self.loop.time,
        )

    def start_again(self, uid: int) -> None:
        """Start a new node for ``uid`` (after :meth:`kill`), as a restarted process:
        the same options and state directory, nothing else kept."""
        self.nodes[uid] = node = self._node(uid)
        self.exit_codes.pop(uid, None)
        self._tasks[uid] = self._tg.create_task(self._life(uid, node))

    def _vehicle_factory(self, uid: int) -> Callable[[], MemoryVehicle] | None:
        if uid not in self.mocks:
            return None

        def connect() -> MemoryVehicle:
            self.vehicles[uid] = MemoryVehicle(self.mocks[uid], clock=self.clocks[uid])
            return self.vehicles[uid]

        return connect

    async def _life(self, uid: int, node: Node) -> None:
        self.exit_codes[uid] = await node.run()

    async def until(self, predicate: Callable[[Formation], bool], limit_s: float = LIMIT_S) -> None:
        """Wait (in virtual time) until ``predicate(self)``.

        Raises:
            AssertionError: it did not hold by virtual time ``limit_s``.
        """
        assert self.loop is not None
        while not predicate(self):
            if self.loop.time() > limit_s:
                raise AssertionError(f"condition not reached by virtual t = {limit_s} s")
            await asyncio.sleep(POLL_S)

    def kill(self, uid: int) -> None:
        """End a node abruptly, as SIGKILL would: its bus is gone now, its tasks cancelled."""
        node = self.nodes[uid]
        if node.bus is not None:
            node.bus.close()
        self._tasks[uid].cancel()
        self.exit_codes[uid] = None

    # -- looking -----------------------------------------------------------------------

    @property
    def now(self) -> float:
        assert self.loop is not None
        return self.loop.time()

    def status(self, uid: int) -> NodeStatus:
        return self.nodes[uid].status

    def all_phase(self, *phases: str, ids: Iterable[int] | None = None) -> bool:
        return all(self.status(i).phase in phases for i in (self.ids if ids is None else ids))

    def plan(self, uid: int) -> dict[str, Any]:
        path = self.state_dir / f"{self.scenario.name}-uav{uid}-plan.json"
        return json.loads(path.read_text(encoding="utf-8"))


def mock_at_home(uid: int, scenario: Scenario, **faults: object) -> MockConfig:
    """A mock on the ground where the scenario starts the UAV (its home), at the origin's
    altitude; odd ids fly the ArduPilot persona, even ids PX4; ``faults`` injected."""
    lat, lon, _ = enu_to_geodetic(scenario.uav(uid).initial_enu_m, scenario.origin)
    return MockConfig(
        sysid=uid,
        persona=Persona.ardupilot() if uid % 2 else Persona.px4(),
        home_lat_deg=float(lat),
        home_lon_deg=float(lon),
        home_alt_m=scenario.origin.alt_m,
        faults=Faults(**faults),  # type: ignore[arg-type]
    )


def epoch_run(
    scenario: Scenario, members: Sequence[int], number: int, **overrides: Any
) -> SimulationResult:
    """What the in-process simulation does in the epoch of ``members``."""
    epoch = build_epoch(scenario, members, number, Overrides(**overrides))
    result = simulate(
        epoch.problem, epoch.schedule, epoch.config, max_rounds=epoch.max_rounds, record=False
    )
    assert result.x is not None
    return result


def epoch_plan(
    scenario: Scenario, members: Sequence[int], number: int, **overrides: Any
) -> list[float]:
    """What the in-process simulation commits for the epoch of ``members``."""
    x = epoch_run(scenario, members, number, **overrides).x
    assert x is not None
    return [float(v) for v in x]
