"""The onboard planner node: one process per UAV, composing the core with the links.

Life of a node (``parallax node``; see ``docs/node.md``):

1. load and validate the scenario (and the node configuration); find this UAV in it;
2. connect to the vehicle over MAVLink and read its position and home (or, in
   simulation, take the position from the scenario);
3. join the mission's Zenoh mesh as a peer (multicast scouting off, explicit endpoints)
   and wait, with a timeout, for the other members;
4. run DSSPA rounds with :func:`planner.core.dsspa.step` — the same pure step that
   ``parallax plan`` runs in-process — publishing its message, gathering its
   neighbours' messages of the round within a round timeout, tolerating missing, late,
   duplicated and malformed ones (counted);
5. once the agreement commits, store the plan on disk (atomically) before using it;
6. build its own mission from the plan, upload it, read it back and compare;
7. keep publishing status for the ground station until SIGINT/SIGTERM.

A member that stays silent past the peer timeout and whose liveliness token is gone is
*lost*: the node re-plans with the formation that remains (:func:`planner.assemble.
without_uavs`), in a new *epoch* that every survivor computes identically; messages carry
their epoch's member list and messages of another epoch are not fused (a smaller member
list that arrives is adopted: the survivors converge on the intersection).

Concurrency: one asyncio task group owned by :func:`run_node` — the planner, the status
publisher and the signal watcher. Blocking MAVLink calls run in worker threads with
explicit timeouts. Every wait is bounded.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import json
import logging
import math
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from links.mesh.bus import Bus, MeshConfig
from links.mesh.errors import MeshError
from planner.assemble import Epoch, Overrides, build_epoch, build_schedule
from planner.core import dsspa, graphs
from planner.errors import PlannerError, ScenarioError
from planner.plan import planfile
from planner.scenario import Scenario

log = logging.getLogger("parallax.node")

EXIT_OK = 0
EXIT_FAILED = 1
FINISHED_PHASES = ("committed", "uploading", "verified", "stopped")
LISTENED_KINDS = frozenset({"state", "status"})
"""What a node hears from its neighbours only (the ground station hears every status)."""


@dataclass(frozen=True)
class NodeOptions:
    """Everything a node needs besides the scenario file's content.

    Attributes:
        node_id: this UAV's id.
        listen: Zenoh endpoints to listen on (loopback by default).
        connect: Zenoh endpoints of other members to connect to.
        vehicle: MAVLink URL of the autopilot, or None (simulation: no upload).
        backend: ``pymavlink`` or ``mavsdk``.
        altitude_frame: ``relative`` (to home) or ``amsl``.
        position_source: ``scenario`` (plan from the scenario's positions, as
            ``parallax plan`` does) or ``vehicle`` (from the vehicle's reported position).
        key: pre-shared mission key, or None.
        state_dir: where the committed plan is stored.
        objective, link_loss, seed: overrides of the scenario (as ``parallax plan``'s).
        join_timeout_s: how long to wait for the other members at start.
        round_timeout_s: how long to wait for a round's expected messages.
        peer_timeout_s: silence after which a member without liveliness is lost.
        round_period_s: least wall time of a round (pacing, e.g. to spare the radio);
            0 runs rounds as fast as the messages arrive. It never changes the plan.
        status_period_s: period of the status messages.
        max_rounds: round limit per epoch (default: the scenario's).
        zenoh_config_file: a JSON5 Zenoh configuration for the field (endpoints unchecked).
        allow_non_loopback: accept non-loopback endpoints.
    """

    node_id: int
    listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    connect: tuple[str, ...] = ()
    vehicle: str | None = None
    backend: str = "pymavlink"
    altitude_frame: str = "relative"
    position_source: str = "scenario"
    key: bytes | None = field(default=None, repr=False)
    state_dir: Path = Path("parallax-state")
    objective: str | None = None
    link_loss: float | None = None
    seed: int | None = None
    join_timeout_s: float = 30.0
    round_timeout_s: float = 2.0
    peer_timeout_s: float = 3.0
    round_period_s: float = 0.0
    status_period_s: float = 0.25
    max_rounds: int | None = None
    zenoh_config_file: Path | None = None
    allow_non_loopback: bool = False

    @property
    def overrides(self) -> Overrides:
        """The scenario overrides, as ``parallax plan`` takes them."""
        return Overrides(
            objective=self.objective,
            link_loss=self.link_loss,
            seed=self.seed,
            max_rounds=self.max_rounds,
        )


@dataclass
class NodeStatus:
    """What the node publishes as ``status`` (and answers to info queries)."""

    phase: str = "starting"
    epoch: int = 0
    members: list[int] = field(default_factory=list)
    round: int = -1
    local_cost: float | None = None
    global_cost: float | None = None
    disagreement: float | None = None
    converged: bool = False
    committed: bool = False
    commit_round: int = -1
    plan_digest: str | None = None
    x: list[float] | None = None
    gdop_m: float | None = None
    verified: bool | None = None
    error: str | None = None
    rejected: dict[str, int] = field(default_factory=dict)
    timeouts: int = 0
    timeouts_to_commit: int | None = None
    started_s: float = 0.0
    joined_s: float | None = None
    committed_s: float | None = None
    messages_sent: int = 0
    bytes_sent: int = 0
    received: dict[str, int] = field(default_factory=dict)

    def body(self) -> dict[str, Any]:
        """A JSON body with finite numbers only (None where unknown)."""

        def fin(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        return {
            "phase": self.phase,
            "epoch": self.epoch,
            "members": list(self.members),
            "round": self.round,
            "local_cost": fin(self.local_cost),
            "global_cost": fin(self.global_cost),
            "disagreement": fin(self.disagreement),
            "converged": self.converged,
            "committed": self.committed,
            "commit_round": self.commit_round,
            "plan_digest": self.plan_digest,
            "x": self.x,
            "gdop_m": fin(self.gdop_m),
            "verified": self.verified,
            "error": self.error,
            "rejected": dict(self.rejected),
            "timeouts": self.timeouts,
            "timeouts_to_commit": self.timeouts_to_commit,
            "join_s": None if self.joined_s is None else fin(self.joined_s - self.started_s),
            "commit_s": None
            if self.committed_s is None or self.joined_s is None
            else fin(self.committed_s - self.joined_s),
            "messages_sent": self.messages_sent,
            "bytes_sent": self.bytes_sent,
            "received": dict(self.received),
            # CLOCK_MONOTONIC is shared by the processes of one machine: the demo
            # compares these across nodes; in the field only the differences above count
            "joined_mono_s": self.joined_s,
            "committed_mono_s": self.committed_s,
        }


class ScheduleLinks:
    """The scenario's link model as the mesh's :class:`~links.mesh.linkmodel.LinkModel`.

    A message from s stamped round t reaches r iff (s, r) is a base-graph edge and the
    seeded model delivers it — exactly what the in-process simulation uses.
    """

    def __init__(self, schedule: graphs.Schedule) -> None:
        self.schedule = schedule

    def accepts(self, sender: int, receiver: int, round: int) -> bool:
        if sender not in self.schedule.nodes or receiver not in self.schedule.nodes:
            return False
        return self.schedule.delivers(sender, receiver, round)


def plan_digest(plan: tuple[int, ...]) -> str:
    """A short digest of a committed (quantised) plan, for status and comparison."""
    return hashlib.blake2b(json.dumps(list(plan)).encode(), digest_size=8).hexdigest()


def plan_document(epoch: Epoch, x: np.ndarray, round_: int, node_id: int) -> dict[str, Any]:
    """The committed plan in the fields of ``parallax plan``'s JSON."""
    scenario, problem = epoch.scenario, epoch.problem
    formation = problem.formation  # built from this epoch's scenario already
    positions = problem.positions(x)
    gdop_m, bound_m = planfile.plan_gdop(scenario, positions)
    return {
        "objective": problem.objective,
        "converged": True,
        "rounds": round_ + 1,
        "disagreement": 0.0,
        "x": [float(v) for v in x],
        "gdop_m": gdop_m,
        "gdop_bound_m": bound_m,
        **planfile.scenario_json(scenario, formation),
        "uavs": planfile.uavs_json(scenario, formation, positions),
        "members": list(epoch.members),
        "epoch": epoch.number,
        "committed_by": node_id,
    }


def store_plan(state_dir: Path, mission: str, node_id: int, doc: dict[str, Any]) -> Path:
    """Write the plan atomically (temp file, fsync, rename) and return its path."""
    state_dir.mkdir(parents=True, exist_ok=True)
    path = state_dir / f"{mission}-uav{node_id}-plan.json"
    tmp = path.with_suffix(".json.tmp")
    with tmp.open("w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=2)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)
    return path


class Node:
    """One UAV's planner: owns the bus, the vehicle link and the planning state."""

    def __init__(
        self,
        scenario: Scenario,
        options: NodeOptions,
        *,
        bus_factory: Callable[[MeshConfig], Bus],
        vehicle_factory: Callable[[], Any] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if options.node_id not in scenario.uav_ids:
            raise ScenarioError("--id", f"UAV {options.node_id} is not in the scenario")
        self.scenario = scenario
        self.options = options
        self.me = options.node_id
        self._bus_factory = bus_factory
        self._vehicle_factory = vehicle_factory
        self._clock = clock
        self.status = NodeStatus(started_s=clock(), members=sorted(scenario.uav_ids))
        self.bus: Bus | None = None
        self.vehicle: Any = None
        self.plan_path: Path | None = None
        self.plan_doc: dict[str, Any] | None = None
        self._stop = asyncio.Event()
        self._malformed = 0
        self._stale_epoch = 0
        self._peer_status: dict[int, dict[str, Any]] = {}
        self._members = tuple(sorted(scenario.uav_ids))
        self._lost: set[int] = set()
        self._committed_peers: set[int] = set()
        self._finished_peers: set[int] = set()
        self._commit_state: dsspa.NodeState | None = None
        self._epoch: Epoch | None = None
        self._last_x: tuple[np.ndarray, np.ndarray] | None = None  # (x, target estimate)
        self._carry: list[Any] = []
        self._status_number = 0
        self._vehicle_info: dict[str, Any] | None = None
        self._start_enu: list[float] | None = None

    # -- public --------------------------------------------------------------------

    def request_stop(self) -> None:
        self._stop.set()

    async def run(self) -> int:
        """The node's whole life; returns the process exit status."""
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._watch_signals())
                main = tg.create_task(self._life())
                tg.create_task(self._publish_status())
                await main
                if self.status.error is None:
                    await self._stop.wait()  # keep reporting status until told to stop
                self._stop.set()
        finally:
            await self._close()
        ok = self.status.error is None and self.status.committed
        if self.vehicle_expected:
            ok = ok and bool(self.status.verified)
        return EXIT_OK if ok else EXIT_FAILED

    @property
    def vehicle_expected(self) -> bool:
        return self._vehicle_factory is not None

    # -- life ----------------------------------------------------------------------

    async def _life(self) -> None:
        try:
            await self._life_steps()
        except (PlannerError, MeshError) as exc:
            self._fail(str(exc))
        except Exception as exc:  # a bug: report it, keep the process alive for status
            log.exception("node %d failed", self.me)
            self._fail(f"{type(exc).__name__}: {exc}")

    def _fail(self, message: str) -> None:
        log.error("UAV %d: %s", self.me, message)
        self.status.error = message
        self.status.phase = "failed"

    async def _life_steps(self) -> None:
        own_position, home = await self._connect_vehicle()
        current = None
        if self.options.position_source == "vehicle":
            if own_position is None:
                raise PlannerError("position_source is 'vehicle' but no vehicle is configured")
            self._start_enu = [float(v) for v in own_position]
        await self._join()
        if self._stop.is_set():
            return
        if self._start_enu is not None:
            current = await self._gather_start_positions()
        while not self._stop.is_set():
            # the epoch's number is the count of members lost: the same on every survivor
            epoch_no = len(self.scenario.uav_ids) - len(self._members)
            epoch = build_epoch(
                self.scenario,
                self._members,
                epoch_no,
                self.options.overrides,
                current_by_id=current,
            )
            outcome = await self._plan(epoch)
            if outcome == "committed":
                break
            if outcome == "stopped":
                return
            if outcome == "excluded":
                raise PlannerError(f"UAV {self.me} was left out of the formation by its peers")
        await self._commit_and_upload(epoch, own_position, home)

    async def _connect_vehicle(self) -> tuple[np.ndarray | None, Any]:
        if self._vehicle_factory is None:
            return None, None
        self.status.phase = "connecting"
        self.vehicle = await asyncio.to_thread(self._vehicle_factory)
        timeout = self.options.join_timeout_s
        position = await asyncio.to_thread(self.vehicle.position, timeout)
        home = await asyncio.to_thread(self.vehicle.home, timeout)
        from planner.core.frames import geodetic_to_enu

        enu = geodetic_to_enu(
            position.lat_deg, position.lon_deg, position.alt_amsl_m, self.scenario.origin
        )
        log.info("UAV %d: vehicle at ENU %s m", self.me, np.round(enu, 1).tolist())
        self._vehicle_info = {
            "autopilot": self.vehicle.info.autopilot.value,
            "system_id": self.vehicle.info.system_id,
            "home": {
                "lat_deg": home.lat_deg,
                "lon_deg": home.lon_deg,
                "alt_amsl_m": home.alt_amsl_m,
            },
            "position": {
                "lat_deg": position.lat_deg,
                "lon_deg": position.lon_deg,
                "alt_amsl_m": position.alt_amsl_m,
                "relative_alt_m": position.relative_alt_m,
            },
        }
        return np.asarray(enu, float), home

    async def _join(self) -> None:
        self.status.phase = "joining"
        members = frozenset(self.scenario.uav_ids)
        schedule = build_schedule(
            self.scenario, seed=self.options.seed, drop_probability=self.options.link_loss
        )
        config = MeshConfig(
            mission=self.scenario.name,
            node_id=self.me,
            members=members,
            key=self.options.key,
            link_model=ScheduleLinks(schedule),
            # hear only the graph's neighbours: their consensus messages and status
            vector_from=frozenset(schedule.neighbours(self.me)),
            filter_kinds=LISTENED_KINDS,
        )
        self.bus = await asyncio.to_thread(self._bus_factory, config)
        self.bus.set_info(self._info())
        peers = members - {self.me}
        deadline = self._clock() + self.options.join_timeout_s
        while not self._stop.is_set():
            if peers <= self.bus.alive():
                break
            if self._clock() > deadline:
                missing = sorted(peers - self.bus.alive())
                raise PlannerError(
                    f"members {missing} did not join within {self.options.join_timeout_s} s"
                )
            await asyncio.sleep(0.02)
        self.status.joined_s = self._clock()
        log.info("UAV %d: all %d members joined", self.me, len(members))

    async def _gather_start_positions(self) -> dict[int, np.ndarray]:
        """Every member's vehicle position, asked over the info queryables.

        With ``position_source = "vehicle"`` the problem depends on where every UAV is
        now, and every node must build the same problem: each asks all the others (the
        answers are the numbers they publish, so all nodes hold the same floats).
        """
        assert self.bus is not None and self._start_enu is not None
        current = {self.me: np.array(self._start_enu)}
        deadline = self._clock() + self.options.join_timeout_s
        for peer in sorted(set(self.scenario.uav_ids) - {self.me}):
            while True:
                try:
                    info = await asyncio.to_thread(self.bus.get_info, peer, 1.0)
                except MeshError:
                    info = {}
                start = info.get("start_enu_m")
                if isinstance(start, list) and len(start) == 3:
                    current[peer] = np.array([float(v) for v in start])
                    break
                if self._clock() > deadline or self._stop.is_set():
                    raise PlannerError(f"UAV {peer} did not tell its start position in time")
                await asyncio.sleep(0.1)
        log.info("UAV %d: planning from the vehicles' own positions", self.me)
        return current

    def _info(self) -> dict[str, Any]:
        """What the node answers on its info queryable (the ground station asks for it)."""
        return {
            "vehicle_state": self._vehicle_info,
            "start_enu_m": self._start_enu,
            "plan": self.plan_doc,
            "node": self.me,
            "mission": self.scenario.name,
            "members": sorted(self.scenario.uav_ids),
            "vehicle": self.options.vehicle,
            "backend": self.options.backend,
            "objective": self.options.objective or self.scenario.objective.name,
        }

    # -- planning ------------------------------------------------------------------

    async def _plan(self, epoch: Epoch) -> str:
        """Run one epoch; return committed / replan / excluded / stopped."""
        assert self.bus is not None
        me, bus, problem, config = self.me, self.bus, epoch.problem, epoch.config
        self.status.phase = "planning"
        self.status.epoch = epoch.number
        self.status.members = list(epoch.members)
        log.info("UAV %d: epoch %d with members %s", me, epoch.number, list(epoch.members))
        state = dsspa.init_state(problem, me)
        state, msg = dsspa.step(state, [], 0, problem=problem, config=config)
        pending: dict[int, dict[int, dsspa.Message]] = {}
        self._committed_peers = set()
        self._finished_peers = set()
        last_heard = {j: self._clock() for j in epoch.members}
        carried, self._carry = self._carry, []
        if carried:  # messages of this epoch that arrived while the last one ended
            self._absorb(carried, epoch, pending, last_heard)
        neighbours = [j for j in epoch.schedule.neighbours(me) if j in epoch.members]
        bus.listen_to(neighbours, LISTENED_KINDS)  # new neighbours after a re-plan
        committed_round = None
        t = 1
        while t < epoch.max_rounds:
            if self._stop.is_set():
                return "stopped"
            self._publish_state(epoch, msg)
            round_started = self._clock()
            expected = {
                j
                for j in neighbours
                if j not in self._finished_peers
                and epoch.schedule.alive(j, t - 1)
                and epoch.schedule.delivers(j, me, t - 1)
            }
            deadline = self._clock() + self.options.round_timeout_s
            while True:
                got = pending.get(t - 1, {})
                if expected <= set(got):
                    break
                left = deadline - self._clock()
                if left <= 0 or self._stop.is_set():
                    self.status.timeouts += 1
                    break
                envs = await bus.areceive(min(left, 0.05))
                outcome = self._absorb(envs, epoch, pending, last_heard)
                if outcome is not None:
                    return outcome
            lost = self._lost_members(epoch, last_heard, neighbours)
            if lost:
                self._lost |= lost
                self._members = tuple(j for j in self._members if j not in lost)
                log.warning("UAV %d: lost members %s; re-planning", me, sorted(lost))
                return "replan"
            pause = self.options.round_period_s - (self._clock() - round_started)
            if pause > 0:
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._stop.wait(), pause)
            inbox = _latest_before(pending, t)
            state, msg = dsspa.step(state, inbox, t, problem=problem, config=config)
            self._report(epoch, state, t)
            if state.agreement.committed is not None and committed_round is None:
                committed_round = t
                self._commit_state = state
                self.status.committed_s = self._clock()
            if committed_round is not None and self._neighbours_done(neighbours):
                # a last message, marked final, so that no neighbour waits for us again
                self._publish_state(epoch, msg, final=True)
                return "committed"
            t += 1
        raise PlannerError(f"no committed plan after {epoch.max_rounds} rounds")

    def _publish_state(self, epoch: Epoch, msg: dsspa.Message, *, final: bool = False) -> None:
        assert self.bus is not None
        body = msg.to_body()
        body["epoch"] = list(epoch.members)
        body["final"] = final
        env = self.bus.publish("state", msg.round, body)
        self.status.messages_sent += 1
        self.status.bytes_sent += len(json.dumps(env.body, separators=(",", ":")))

    def _absorb(
        self,
        envs: list[Any],
        epoch: Epoch,
        pending: dict[int, dict[int, dsspa.Message]],
        last_heard: dict[int, float],
    ) -> str | None:
        """File received envelopes; return "replan"/"excluded" on a membership change."""
        now = self._clock()
        for k, env in enumerate(envs):
            if env.sender in last_heard:
                last_heard[env.sender] = now
            if env.kind == "status":
                self._peer_status[env.sender] = st = dict(env.body)
                if st.get("members") == list(epoch.members) and st.get("committed"):
                    self._committed_peers.add(env.sender)
                    if st.get("phase") in FINISHED_PHASES:  # out of its planning loop
                        self._finished_peers.add(env.sender)
                continue
            if env.kind != "state":
                continue
            body = dict(env.body)
            members = body.pop("epoch", None)
            final = body.pop("final", False)
            if not isinstance(members, list) or not all(
                isinstance(m, int) and not isinstance(m, bool) for m in members
            ):
                self._malformed += 1
                continue
            if tuple(members) != epoch.members:
                theirs = set(members)
                if theirs < set(epoch.members):  # they lost someone we have not yet
                    if self.me not in theirs:
                        return "excluded"
                    lost = set(epoch.members) - theirs
                    self._lost |= lost
                    self._members = tuple(sorted(theirs))
                    log.warning(
                        "UAV %d: peer %d re-planned without %s; following",
                        self.me,
                        env.sender,
                        sorted(lost),
                    )
                    self._carry = list(envs[k:])  # the new epoch's first messages
                    return "replan"
                self._stale_epoch += 1
                continue
            try:
                msg = dsspa.Message.from_body(
                    env.sender, env.round, body, epoch.problem.formation.dim
                )
            except (ValueError, TypeError, KeyError):
                self._malformed += 1
                continue
            pending.setdefault(env.round, {})[env.sender] = msg
            if msg.committed:
                self._committed_peers.add(env.sender)
            if final is True and msg.committed:
                self._finished_peers.add(env.sender)
        return None

    def _lost_members(
        self, epoch: Epoch, last_heard: dict[int, float], neighbours: list[int]
    ) -> set[int]:
        """Members whose liveliness token is gone and that have been silent past the peer
        timeout — for a neighbour, whose messages the rounds wait for, past a round timeout
        if that is shorter."""
        assert self.bus is not None
        alive = self.bus.alive()
        now = self._clock()
        peer, round_ = self.options.peer_timeout_s, self.options.round_timeout_s

        def silent_for(j: int) -> float:
            return min(peer, round_) if j in neighbours else peer

        return {
            j
            for j in epoch.members
            if j != self.me and j not in alive and now - last_heard.get(j, now) > silent_for(j)
        }

    def _neighbours_done(self, neighbours: list[int]) -> bool:
        """True once every neighbour is known to have committed.

        A node stops stepping only then: its neighbours no longer need its messages to
        commit, and its last message (marked final) tells them not to wait for it.
        """
        return set(neighbours) <= self._committed_peers | self._finished_peers

    def _report(self, epoch: Epoch, state: dsspa.NodeState, t: int) -> None:
        st = self.status
        st.round = t
        st.local_cost = state.local_cost
        self._last_x = (state.x, dsspa.target_estimate(epoch.problem, epoch.config, self.me, t))
        st.disagreement = state.disagreement
        st.converged = state.converged
        st.rejected = self._rejections()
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
                self.me,
                st.plan_digest,
                t,
                st.gdop_m,
            )
        if t % 25 == 0:
            log.debug(
                "UAV %d: round %d cost %.6g dis %.3g",
                self.me,
                t,
                state.local_cost,
                state.disagreement,
            )
        self._epoch = epoch

    def _rejections(self) -> dict[str, int]:
        out = dict(self.bus.rejections()) if self.bus is not None else {}
        out["malformed_body"] = self._malformed
        out["stale_epoch"] = self._stale_epoch
        return out

    # -- commit, store, upload --------------------------------------------------------

    async def _commit_and_upload(self, epoch: Epoch, own_position: Any, home: Any) -> None:
        assert self._commit_state is not None
        committed = self._commit_state.agreement.committed
        assert committed is not None
        doc = plan_document(epoch, committed.x(), self.status.commit_round, self.me)
        doc["plan_digest"] = plan_digest(committed.plan)
        self.plan_doc = doc
        self.plan_path = store_plan(self.options.state_dir, self.scenario.name, self.me, doc)
        log.info("UAV %d: plan stored in %s", self.me, self.plan_path)
        if self.vehicle is None:
            self.status.phase = "committed"
            return
        self.status.phase = "uploading"
        from links.mavlink.link import upload_and_verify
        from planner.plan.document import parse_plan
        from planner.plan.mission import build_mission

        uav = parse_plan(doc).uav(self.me)
        position = await asyncio.to_thread(self.vehicle.position, self.options.join_timeout_s)
        items = build_mission(uav, position, home, altitude_frame=self.options.altitude_frame)
        try:
            got = await asyncio.to_thread(upload_and_verify, self.vehicle, items)
        except Exception as exc:
            self.status.verified = False
            raise PlannerError(f"mission upload failed: {exc}") from exc
        self.status.verified = True
        self.status.phase = "verified"
        log.info("UAV %d: %d mission items uploaded and verified", self.me, len(got))

    # -- background tasks ------------------------------------------------------------

    async def _publish_status(self) -> None:
        period = self.options.status_period_s
        while not self._stop.is_set():
            if self.bus is not None and not self.bus.closed:
                self.status.rejected = self._rejections()
                inbox = self.bus.stats().inbox
                self.status.received = {
                    "messages": inbox.messages_received,
                    "bytes": inbox.bytes_received,
                    "filtered": inbox.filtered,
                    "accepted": inbox.accepted,
                }
                if self._epoch is not None and self._last_x is not None:
                    x, target = self._last_x  # this node's estimate of the global objective
                    self.status.global_cost = self._epoch.problem.global_cost(x, target)
                body = self.status.body()
                with contextlib.suppress(MeshError):
                    self.bus.publish("status", self._next_status_number(), body)
                    self.bus.set_info({**self._info(), "status": body})
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop.wait(), period)
        if self.bus is not None and not self.bus.closed:  # a last word on the way out
            self.status.phase = "stopped" if self.status.error is None else self.status.phase
            with contextlib.suppress(MeshError):
                self.bus.publish("status", self._next_status_number(), self.status.body())

    def _next_status_number(self) -> int:
        """Status messages are numbered on their own (the envelope's ``round``).

        The link model decides per (sender, receiver, round): a status stamped with a
        DSSPA round that no longer advances would meet the same fate every time, so a
        finished node's status could never reach a neighbour that missed it once.
        """
        self._status_number += 1
        return self._status_number

    async def _watch_signals(self) -> None:
        loop = asyncio.get_running_loop()
        installed = []
        for sig in (signal.SIGINT, signal.SIGTERM):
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
            with contextlib.suppress(Exception):
                await asyncio.to_thread(self.vehicle.close)


def _latest_before(pending: dict[int, dict[int, dsspa.Message]], t: int) -> list[dsspa.Message]:
    """The newest message of each sender stamped before round t, sorted by sender.

    Consumed rounds are removed from ``pending``.
    """
    newest: dict[int, dsspa.Message] = {}
    for rnd in sorted(r for r in pending if r < t):
        newest.update(pending.pop(rnd))
    return [newest[j] for j in sorted(newest)]
