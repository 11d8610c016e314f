"""The preview's web server (aiohttp): the page, its static files, the state as JSON,
updates pushed as server-sent events, and the plan's downloads.

Routes: ``/`` the page; ``/static/…`` its files (Leaflet and uPlot shipped in the
package); ``/api/state`` everything now; ``/api/events`` a ``text/event-stream`` of
updates (at most :data:`PUSH_PERIOD_S` apart, :data:`MAX_STREAMS` at once);
``/download/NAME`` the plan's files. Only GET is served; anything else is refused
without touching the state.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import json
import re
from collections.abc import Awaitable, Callable
from importlib import resources
from pathlib import Path
from typing import Any

from aiohttp import web

from planner.apps.web.state import LiveState
from planner.errors import ScenarioError

PUSH_PERIOD_S = 0.25
"""Least time between two pushed updates to one page."""
KEEPALIVE_S = 15.0
"""A comment line is sent after this much silence (proxies close idle streams)."""
MAX_STREAMS = 32
"""Most event streams open at once; more are answered 503."""
DEFAULT_ADDRESS = "127.0.0.1:8080"
_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


def static_dir() -> Path:
    """The page's files, inside the installed package."""
    return Path(str(resources.files("planner.apps.web") / "static"))


def parse_address(text: str, *, allow_non_loopback: bool = False) -> tuple[str, int]:
    """``HOST:PORT`` (or ``PORT``) → (host, port); a non-loopback host needs the opt-in."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = "127.0.0.1", text
    host = host.strip("[]") or "127.0.0.1"
    if host == "localhost":
        host = "127.0.0.1"
    try:
        port = int(port_text)
        addr = ipaddress.ip_address(host)
    except ValueError:
        raise ScenarioError(
            "--serve", f"expected HOST:PORT with an IP address, got {text!r}"
        ) from None
    if not 0 <= port <= 65535:
        raise ScenarioError("--serve", f"port must be 0..65535, got {port}")
    if not addr.is_loopback and not allow_non_loopback:
        raise ScenarioError(
            "--serve", f"{host} is not a loopback address; add --allow-non-loopback to serve it"
        )
    return host, port


class PreviewServer:
    """The web app over a :class:`LiveState`; ``tiles`` is the operator's tile URL template
    (``{z}/{x}/{y}``) or None for the scaled grid."""

    def __init__(
        self, state: LiveState, *, tiles: str | None = None, attribution: str = ""
    ) -> None:
        self.state = state
        self.tiles = tiles
        self.attribution = attribution
        self.streams = 0
        self.app = web.Application(client_max_size=1024, middlewares=[_security_headers])
        self.app.router.add_get("/", self.index)
        self.app.router.add_get("/api/state", self.snapshot)
        self.app.router.add_get("/api/events", self.events)
        self.app.router.add_get("/download/{name}", self.download)
        self.app.router.add_static("/static/", static_dir(), follow_symlinks=False)
        self._runner: web.AppRunner | None = None
        self.url: str | None = None

    def config(self) -> dict[str, Any]:
        return {"tiles": self.tiles, "attribution": self.attribution}

    async def index(self, _request: web.Request) -> web.FileResponse:
        return web.FileResponse(static_dir() / "index.html")

    async def snapshot(self, _request: web.Request) -> web.Response:
        msg, _, _ = self.state.update(0, -1)
        return web.json_response({**msg, "config": self.config()}, dumps=_dumps)

    async def download(self, request: web.Request) -> web.Response:
        name = request.match_info["name"]
        found = self.state.download(name) if _NAME.match(name) else None
        if found is None:
            raise web.HTTPNotFound(text=f"no download {name!r} (no plan yet?)\n")
        content_type, body = found
        return web.Response(
            body=body,
            content_type=content_type,
            headers={"Content-Disposition": f'attachment; filename="{name}"'},
        )

    async def events(self, request: web.Request) -> web.StreamResponse:
        if self.streams >= MAX_STREAMS:
            raise web.HTTPServiceUnavailable(text="too many open event streams\n")
        self.streams += 1
        try:
            resp = web.StreamResponse(
                headers={"Content-Type": "text/event-stream", "Cache-Control": "no-cache"}
            )
            await resp.prepare(request)
            await self._stream(resp)
            return resp
        finally:
            self.streams -= 1

    async def _stream(self, resp: web.StreamResponse) -> None:
        since, version, quiet = 0, -1, 0.0
        last: str | None = None
        with contextlib.suppress(ConnectionResetError, ConnectionError):
            while True:
                msg, since, version = self.state.update(since, version)
                if version_changed := "plan" in msg:
                    msg["config"] = self.config()
                text = _dumps(msg)
                if text != last or version_changed:
                    await resp.write(f"data: {text}\n\n".encode())
                    last, quiet = text, 0.0
                elif quiet >= KEEPALIVE_S:
                    await resp.write(b": keep-alive\n\n")
                    quiet = 0.0
                await asyncio.sleep(PUSH_PERIOD_S)
                quiet += PUSH_PERIOD_S

    async def start(self, host: str, port: int) -> str:
        """Bind and serve; returns the page's URL (the bound port when ``port`` is 0)."""
        self._runner = web.AppRunner(
            self.app, access_log=None, handle_signals=False, shutdown_timeout=1.0
        )
        await self._runner.setup()
        site = web.TCPSite(self._runner, host, port)
        await site.start()
        server = site._server  # the bound socket's real port (port 0 picks one)
        sockets = getattr(server, "sockets", None) or []
        bound = sockets[0].getsockname()[1] if sockets else port
        self.url = f"http://{host}:{bound}/"
        return self.url

    async def stop(self) -> None:
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None


@web.middleware
async def _security_headers(
    request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
) -> web.StreamResponse:
    resp = await handler(request)
    resp.headers.setdefault("X-Content-Type-Options", "nosniff")
    resp.headers.setdefault("Referrer-Policy", "no-referrer")
    return resp


def _dumps(obj: Any) -> str:
    return json.dumps(obj, allow_nan=False, separators=(",", ":"))
