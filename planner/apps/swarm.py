"""The local formation demo: one node process and one mock vehicle per UAV, on loopback.

:func:`run_swarm` starts the children (:mod:`planner.apps.swarm_launch`), watches the
nodes' status messages through a ground-station observer
(:mod:`planner.runtime.groundstation`) until every mission is verified or failed or the
timeout passes, stops every child by its PID and judges what they left behind
(:mod:`planner.apps.swarm_result`). What the demo
prints is here: the live lines go to ``show``, the summary is :func:`describe`.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

from links.ports import free_loopback_ports
from planner.apps import swarm_loop
from planner.apps.processes import ChildProcess, stop_all
from planner.apps.swarm_launch import (
    Launch,
    SwarmOptions,
    launch,
    start_mocks,
    start_nodes,
    wait_listening,
)
from planner.apps.swarm_result import SwarmResult, summarise
from planner.runtime.groundstation import TABLE_HEADER, Observer, observer_config
from planner.scenario import Scenario

__all__ = ["ChildProcess", "SwarmOptions", "SwarmResult", "describe", "run_swarm"]

NODE_GRACE_S = 10.0
"""How long the nodes, all told to stop at once, have to end before SIGKILL."""
MOCK_GRACE_S = 5.0
"""The same for the mock vehicles (stopped after the nodes)."""
OBSERVER_CLOSE_S = 10.0
"""Longest wait for the demo's own Zenoh session to close (it is left to the exit then)."""


def close_within(close: Callable[[], None], timeout_s: float, out: Report) -> None:
    """Run ``close`` in a daemon thread and wait for it at most ``timeout_s``: a session
    that does not close (seen once under heavy load) must not keep the demo from ending."""
    t = threading.Thread(target=close, name="close-observer", daemon=True)
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        out.note(f"the ground station's Zenoh session did not close within {timeout_s:g} s")


class Report(Protocol):
    """Where the demo reports: a status that changes (``show``) and lines that stay
    (``note``); :class:`planner.apps.terminal.LiveStatus` is one."""

    def show(
        self, headline: str, rows: Sequence[Sequence[str]] = (), header: Sequence[str] = ()
    ) -> None: ...

    def note(self, line: str) -> None: ...


class _Lines:
    """A :class:`Report` that hands every status and note to ``show`` as a line."""

    def __init__(self, show: Callable[[str], None]) -> None:
        self._show = show

    def show(
        self, headline: str, rows: Sequence[Sequence[str]] = (), header: Sequence[str] = ()
    ) -> None:
        self._show(headline)

    def note(self, line: str) -> None:
        self._show(line)


def run_swarm(
    scenario_path: Path,
    options: SwarmOptions,
    *,
    show: Callable[[str], None] = print,
    report: Report | None = None,
) -> SwarmResult:
    """Run the demo; see the module docstring. Never leaves a child process behind.

    Progress goes to ``report`` (start-up phases with counts, then the consensus), or
    as lines to ``show`` when no report is given."""
    out: Report = report if report is not None else _Lines(show)
    run = launch(scenario_path, options)
    scenario = run.scenario
    mocks: dict[int, ChildProcess] = {}
    nodes: dict[int, ChildProcess] = {}
    observer_bus = None
    loop = None
    t_start = time.monotonic()
    try:
        urls = start_mocks(run, mocks, out)
        ports = dict(zip(scenario.uav_ids, free_loopback_ports(len(scenario.uav_ids)), strict=True))
        seed_ep = f"tcp/127.0.0.1:{ports[min(scenario.uav_ids)]}"
        out.note(f"starting {len(scenario.uav_ids)} planner nodes (Zenoh seed {seed_ep})")
        start_nodes(run, urls, ports, nodes)
        from links.mesh.zenoh_bus import ZenohBus, zenoh_config

        # every node's endpoint: the ground station joins through whichever is up first
        # (Zenoh retries an endpoint that is not listening yet with a growing back-off)
        endpoints = [f"tcp/127.0.0.1:{ports[uid]}" for uid in scenario.uav_ids]
        # join once the seed listens, so that Zenoh's back-off does not hide the start
        wait_listening(ports[min(scenario.uav_ids)], nodes, out, min(60.0, options.timeout_s))
        watcher = observer_config(scenario, run.key, run.roster)
        observer_bus = ZenohBus(watcher, zenoh_config(connect=endpoints))
        obs = Observer(scenario, observer_bus)
        finished = _watch(scenario, obs, nodes, options, out)
        if finished and options.emitter is not None:
            loop = _close_loop(run, obs, nodes, seed_ep, out)
        statuses = dict(obs.statuses)
        _linger(obs, options, seed_ep, out)
    finally:
        # the children first, whatever the ground station's session does on closing
        codes = stop_all(nodes.values(), NODE_GRACE_S)  # all at once, one grace period
        exit_codes = dict(zip(nodes, codes, strict=True))
        stop_all(mocks.values(), MOCK_GRACE_S)
        if observer_bus is not None:
            close_within(observer_bus.close, OBSERVER_CLOSE_S, out)
    wall_s = time.monotonic() - t_start
    result = summarise(
        scenario, options, statuses, exit_codes, finished, run.workdir, run.state_dir, urls, wall_s
    )
    if options.emitter is not None:
        result.loop = loop
        if loop is None or not loop.ok:
            result.ok = False
            result.message += "; closed loop: " + ("not run" if loop is None else loop.message)
    return result


def _close_loop(
    run: Launch, obs: Observer, nodes: dict[int, ChildProcess], seed_ep: str, out: Report
) -> swarm_loop.LoopSummary:
    """Start the emitter, watch the loop for ``loop_s``, stop the emitter."""
    from planner.apps.emitter import parse_emitter

    assert run.options.emitter is not None
    truth = parse_emitter(run.options.emitter)
    t0 = time.time()
    key = None if run.key_file is None else str(run.key_file)
    cmd = swarm_loop.emitter_command(str(run.scenario_path), seed_ep, run.options.emitter, key, t0)
    emitter = run.start("emitter", cmd)
    out.note(f"emitter started (PID {emitter.pid}); the nodes measure, agree and re-plan")
    alive = {i for i, p in nodes.items() if p.popen.poll() is None}
    try:
        return swarm_loop.watch_loop(run.scenario, obs, truth, t0, run.options.loop_s, out, alive)
    finally:
        emitter.stop(5.0)


def _linger(obs: Observer, options: SwarmOptions, seed_ep: str, out: Report) -> None:
    """Keep watching for ``options.linger_s`` s (for a preview); Ctrl-C ends it."""
    if options.linger_s <= 0:
        return
    out.note(
        f"formation stays up for {options.linger_s:g} s (Zenoh seed {seed_ep}); Ctrl-C ends it"
    )
    with contextlib.suppress(KeyboardInterrupt):
        end = time.monotonic() + options.linger_s
        while time.monotonic() < end:
            obs.poll(0.5)


def _watch(
    scenario: Scenario,
    obs: Observer,
    nodes: dict[int, ChildProcess],
    options: SwarmOptions,
    out: Report,
) -> bool:
    ids = set(scenario.uav_ids)
    killed: set[int] = set()
    joined_at: float | None = None

    def done(o: Observer) -> bool:
        live = ids - killed
        finished = {
            i
            for i, s in o.statuses.items()
            if s.get("verified") is not None or s.get("phase") == "failed"
        }
        exited = {i for i, p in nodes.items() if p.popen.poll() is not None}
        if joined_at is None and _ended_before_joining(nodes, exited - killed, out):
            return True  # the others would wait for it until their join timeout
        return live <= finished | exited

    def tick(o: Observer) -> None:
        nonlocal joined_at
        if (
            joined_at is None
            and len(o.statuses) == len(ids)
            and all(s.get("joined_mono_s") is not None for s in o.statuses.values())
        ):
            joined_at = time.monotonic()
        for uid, after in options.kill:
            if (
                uid not in killed
                and joined_at is not None
                and time.monotonic() - joined_at >= after
            ):
                nodes[uid].kill()
                killed.add(uid)
                out.note(f"killed node {uid} (PID {nodes[uid].pid}) as asked")
        if joined_at is None:
            joined = sum(1 for s in o.statuses.values() if s.get("joined_mono_s") is not None)
            out.show(
                f"planner nodes starting… heard {len(o.statuses)}/{len(ids)}, "
                f"all members joined on {joined}/{len(ids)}",
                o.rows(),
                TABLE_HEADER,
            )
        else:
            out.show(o.summary_line(), o.rows(), TABLE_HEADER)

    finished = obs.wait_until(done, options.timeout_s, every=0.5, show=tick)
    tick(obs)
    return finished


def _ended_before_joining(nodes: dict[int, ChildProcess], exited: set[int], out: Report) -> bool:
    """True (and said) if a node ended with an error before the formation joined: it
    can never join (e.g. its Zenoh port was taken), so the demo stops at once."""
    failed = sorted(i for i in exited if nodes[i].popen.returncode != 0)
    for i in failed:
        out.note(
            f"node {i} exited with code {nodes[i].popen.returncode} before the formation "
            f"joined (see {nodes[i].log_path}); stopping the demo"
        )
    return bool(failed)


def describe(result: SwarmResult) -> str:
    """A person-readable summary of a demo run."""
    lines = []
    t = result.timings
    if result.plan is not None:
        p = result.plan
        lines.append(
            f"committed plan: objective {p['objective']}, network GDOP "
            f"{p['gdop_m']:.3f} m (physical bound {p['gdop_bound_m']:.3f} m)"
        )
        radii = ", ".join(f"{p['x'][2 * q]:.2f}" for q in range(len(p["x"]) // 2))
        lines.append(f"ring radii [m]: {radii}")
    j2c = t.get("joined_to_committed_s")
    lines.append(
        f"rounds to commit: {t.get('commit_rounds')}; all joined → all committed: "
        f"{'n/a' if j2c is None else f'{j2c:.2f} s'}; wall {t['wall_s']:.1f} s"
    )
    tr = result.traffic
    if tr.get("messages_per_node_per_round") is not None:
        lines.append(
            f"traffic per node per round: sent {tr['messages_per_node_per_round']:.2f} "
            f"messages, {tr['bytes_per_node_per_round']:.0f} bytes; received "
            f"{tr['received_messages_per_node_per_round']:.1f} messages, "
            f"{tr['received_bytes_per_node_per_round']:.0f} bytes "
            f"({tr['decoded_messages_per_node_per_round']:.1f} decoded)"
        )
    for v in result.vehicles:
        mark = "verified" if v["verified"] else ("killed" if v["killed"] else "NOT verified")
        extra = f" ({v['error']})" if v.get("error") else ""
        lines.append(f"  UAV {v['id']:>3} {v['autopilot']:<9} {v['vehicle']}: {mark}{extra}")
    if result.loop is not None or "closed loop" in result.message:
        lines.extend(swarm_loop.describe_loop(result.loop))
    lines.append(("OK: " if result.ok else "FAILED: ") + result.message)
    lines.append(f"logs and stored plans: {result.workdir}")
    return "\n".join(lines)
