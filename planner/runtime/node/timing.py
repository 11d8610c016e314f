"""The node's waits: bounded, interrupted by its stop event, on the event loop's clock.

Every timeout of the node is an asyncio timer of the running loop, and the node's clock
must be that loop's (``time.monotonic`` for the default loop). Tests run nodes on a loop
whose clock is virtual, so the same waits take no wall time there.
"""

from __future__ import annotations

import asyncio
import contextlib


async def pause(stop: asyncio.Event, seconds: float) -> bool:
    """Wait ``seconds`` or until ``stop`` is set; return True if stopped."""
    if stop.is_set():
        return True
    if seconds <= 0:
        await asyncio.sleep(0)
        return stop.is_set()
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(stop.wait(), seconds)
    return stop.is_set()
