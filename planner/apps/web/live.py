"""Feeding the page and serving it: a worker thread reads the Zenoh mesh into the
:class:`~planner.apps.web.state.LiveState` (statuses, the committed plan once every
member has it, the vehicles' positions), while the asyncio loop serves the page until
SIGINT or SIGTERM.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from links.mesh.bus import Bus
from links.mesh.errors import MeshError
from planner.apps.web import export
from planner.apps.web.server import PreviewServer
from planner.apps.web.state import LiveState
from planner.apps.web.view import formation_view
from planner.errors import PlannerError, ScenarioError
from planner.plan.document import Plan
from planner.runtime.groundstation import Observer
from planner.scenario import Scenario

INFO_PERIOD_S = 5.0
"""How often the vehicles' positions are asked for (each node's info queryable)."""
INFO_TIMEOUT_S = 0.5


def publish_plan(
    state: LiveState,
    plan: Plan,
    scenario: Scenario | None,
    qgc: Mapping[int, dict[str, Any]],
    vehicles: Mapping[int, Any] | None = None,
) -> None:
    """Put ``plan`` (its view and downloads) on the page."""
    view = formation_view(plan, scenario, vehicles)
    state.set_plan(view, export.downloads(plan, view, qgc))


class MeshFeeder:
    """Reads the mesh into ``state`` until stopped. ``on_plan(plan, vehicles)`` is called
    (in this thread) for every newly committed plan and returns the QGC documents."""

    def __init__(
        self,
        state: LiveState,
        scenario: Scenario,
        bus: Bus,
        *,
        on_plan: Callable[[Plan, dict[int, Any]], Mapping[int, dict[str, Any]]],
        fetch: Callable[[Observer], tuple[Plan, dict[int, Any]]],
        committed: Callable[[Observer], bool],
    ) -> None:
        self.state = state
        self.scenario = scenario
        self.observer = Observer(scenario, bus, on_status=state.update_status)
        self.on_plan, self.fetch, self.committed = on_plan, fetch, committed
        self.digest: str | None = None
        self.error: str | None = None

    def run(self, stop: threading.Event) -> None:
        next_info = 0.0
        while not stop.is_set():
            self.observer.poll(0.2)
            digests = self.observer.digests()
            if self.committed(self.observer) and digests and digests != {self.digest}:
                try:
                    plan, vehicles = self.fetch(self.observer)
                except PlannerError as exc:
                    self.state.note = str(exc)
                    continue
                self.digest = next(iter(digests))
                qgc = self.on_plan(plan, vehicles)
                publish_plan(self.state, plan, self.scenario, qgc, vehicles)
            if time.monotonic() >= next_info:
                self._positions(stop)
                next_info = time.monotonic() + INFO_PERIOD_S

    def _positions(self, stop: threading.Event) -> None:
        for uid in sorted(self.observer.statuses):
            if stop.is_set():
                return
            try:
                info = self.observer.bus.get_info(uid, INFO_TIMEOUT_S)
            except MeshError:
                continue
            if isinstance(info, dict):
                self.state.backfill(uid, info)  # the rounds from before we attached
            vehicle = info.get("vehicle_state") if isinstance(info, dict) else None
            if isinstance(vehicle, dict) and isinstance(vehicle.get("position"), dict):
                self.state.update_position(uid, vehicle["position"])


def serve(
    server: PreviewServer,
    host: str,
    port: int,
    *,
    show: Callable[[str], None],
    background: Callable[[threading.Event], None] | None = None,
) -> int:
    """Serve the page until SIGINT/SIGTERM (or ``background`` ends with an error); 0."""
    return asyncio.run(_serve(server, host, port, show, background))


async def _serve(
    server: PreviewServer,
    host: str,
    port: int,
    show: Callable[[str], None],
    background: Callable[[threading.Event], None] | None,
) -> int:
    loop = asyncio.get_running_loop()
    try:
        url = await server.start(host, port)
    except OSError as exc:
        raise ScenarioError(
            "--serve", f"cannot listen on {host}:{port}: {exc.strerror or exc}"
        ) from None
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            loop.add_signal_handler(sig, stop.set)
    show(f"serving the preview on {url} (Ctrl-C stops it)")
    halt = threading.Event()
    worker = None
    failure: list[BaseException] = []
    if background is not None:

        def work() -> None:
            try:
                background(halt)
            except BaseException as exc:  # reported by the main thread
                failure.append(exc)
                loop.call_soon_threadsafe(stop.set)

        worker = threading.Thread(target=work, name="preview-mesh", daemon=True)
        worker.start()
    try:
        await stop.wait()
    finally:
        halt.set()
        if worker is not None:
            await asyncio.to_thread(worker.join, 10.0)
        await server.stop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.remove_signal_handler(sig)
    if failure:
        raise failure[0]
    return 0
