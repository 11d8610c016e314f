"""An asyncio event loop on a virtual clock, for deterministic tests of timed code.

``loop.time()`` starts at 0 and moves only when the loop has nothing to do: no ready
callback, no I/O event, no worker thread (``run_in_executor``, ``asyncio.to_thread``)
still running. Then it jumps to the next timer. Timeouts, pacing and periods therefore
take no wall time, and what happens in which order depends only on the code, not on
how busy the machine is. While a worker thread runs the clock stands still and the loop
waits for it for real.
"""

from __future__ import annotations

import asyncio
import selectors
from collections.abc import Callable
from typing import Any

WORKER_POLL_S = 0.05
"""Real time the loop waits at once for a worker thread (the clock stands still)."""


class _Selector:
    """The loop's selector, made to jump the virtual clock instead of sleeping."""

    def __init__(self, loop: VirtualTimeLoop, inner: selectors.BaseSelector) -> None:
        self._loop = loop
        self._inner = inner

    def select(self, timeout: float | None = None) -> list[Any]:
        events = self._inner.select(0)
        if events or timeout == 0:
            return events
        if self._loop.workers:
            wait = WORKER_POLL_S if timeout is None else min(timeout, WORKER_POLL_S)
            return self._inner.select(wait)
        if timeout is None:  # nothing scheduled at all: only another thread can wake us
            return self._inner.select(None)
        self._loop.advance(timeout)
        return []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """A selector event loop whose :meth:`time` is virtual (see the module doc)."""

    def __init__(self) -> None:
        super().__init__()
        self._now = 0.0
        self.workers = 0
        self._selector = _Selector(self, self._selector)  # type: ignore[assignment]

    def time(self) -> float:
        return self._now

    def advance(self, seconds: float) -> None:
        """Move the clock forward (the loop does it by itself when idle)."""
        self._now += max(0.0, seconds)

    def run_in_executor(self, executor: Any, func: Callable[..., Any], *args: Any) -> Any:
        future = super().run_in_executor(executor, func, *args)
        self.workers += 1
        future.add_done_callback(self._worker_done)
        return future

    def _worker_done(self, _future: Any) -> None:
        self.workers -= 1
