"""Progress and live status on the terminal: redrawn in place on a terminal (rich), and
on a pipe or a file printed as plain lines, only when they change, at a bounded rate.

:class:`LiveStatus` is what ``parallax swarm``, ``preview``, ``plan`` and ``experiments``
show while they work; :func:`eta_text` and :class:`RoundEta` estimate the time left.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import IO, Any

PIPE_INTERVAL_S = 1.0
"""Least time between two status lines on a pipe (a change waits for the next slot)."""


class LiveStatus:
    """A status (a headline, optional rows of a table, optional progress fraction).

    On a terminal the status is one rich ``Live`` region redrawn in place (at most 4
    times a second); elsewhere :meth:`show` prints the headline when it differs from the
    last one printed and at least ``interval_s`` has passed, and :meth:`close` prints the
    last one if it was held back. :meth:`note` prints a permanent line either way.
    """

    def __init__(
        self,
        stream: IO[str] | None = None,
        *,
        interval_s: float = PIPE_INTERVAL_S,
        tty: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = _isatty(self.stream) if tty is None else tty
        self.interval_s = interval_s
        self.clock = clock
        self._printed: str | None = None
        self._pending: str | None = None
        self._printed_at = -math.inf
        self._live: Any = None
        self._console: Any = None
        if self.tty:
            from rich.console import Console
            from rich.live import Live

            self._console = Console(file=self.stream, highlight=False, force_terminal=True)
            self._live = Live(console=self._console, refresh_per_second=4, transient=False)
            self._live.start()

    def __enter__(self) -> LiveStatus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def show(
        self,
        headline: str,
        rows: Sequence[Sequence[str]] = (),
        header: Sequence[str] = (),
        fraction: float | None = None,
    ) -> None:
        """Show the current status (see the class docstring)."""
        if self._live is not None:
            self._live.update(_renderable(headline, rows, header, fraction))
            return
        if headline == self._printed:
            self._pending = None
            return
        self._pending = headline
        if self.clock() - self._printed_at >= self.interval_s:
            self._emit(headline)

    def note(self, line: str) -> None:
        """A line that stays (a phase finished, a warning)."""
        if self._console is not None:
            self._console.print(line, markup=False, highlight=False)
        else:
            print(line, file=self.stream, flush=True)
            self._printed = line

    def close(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None
        elif self._pending is not None:
            self._emit(self._pending)

    def _emit(self, line: str) -> None:
        print(line, file=self.stream, flush=True)
        self._printed, self._pending, self._printed_at = line, None, self.clock()


def _isatty(stream: IO[str]) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def _renderable(
    headline: str, rows: Sequence[Sequence[str]], header: Sequence[str], fraction: float | None
) -> Any:
    from rich.console import Group
    from rich.progress_bar import ProgressBar
    from rich.table import Table
    from rich.text import Text

    parts: list[Any] = [Text(headline)]
    if fraction is not None:
        parts.append(ProgressBar(total=1.0, completed=max(0.0, min(1.0, fraction)), width=50))
    if rows:
        table = Table(*header, box=None, pad_edge=False, header_style="bold")
        for col in table.columns[1:]:
            col.justify = "right"
        for row in rows:
            table.add_row(*row)
        parts.append(table)
    return Group(*parts)


def eta_text(seconds: float | None) -> str:
    """``about 1 min 20 s left`` (``time left unknown`` when None or not finite)."""
    if seconds is None or not math.isfinite(seconds):
        return "time left unknown"
    s = max(0, round(seconds))
    if s < 60:
        return f"about {s} s left"
    return f"about {s // 60} min {s % 60:02d} s left"


class RoundEta:
    """Time left of a DSSPA run from its progress reports.

    Fits log10(disagreement) against the round over the last ``window`` reports; the
    rounds left are those until the disagreement reaches ``tolerance`` plus ``patience``
    (converged for that long before committing), at most ``max_rounds`` − round; times
    the measured seconds per round.
    """

    def __init__(
        self,
        max_rounds: int,
        tolerance: float,
        patience: int,
        *,
        window: int = 8,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.max_rounds, self.tolerance, self.patience = max_rounds, tolerance, patience
        self.clock = clock
        self.start = clock()
        self.points: deque[tuple[int, float]] = deque(maxlen=window)

    def rounds_left(self, t: int, disagreement: float, committed: int) -> int:
        cap = max(0, self.max_rounds - t - 1)
        if disagreement > 0 and math.isfinite(disagreement):
            self.points.append((t, math.log10(disagreement)))
        if committed or disagreement <= self.tolerance:
            return min(cap, self.patience)
        if len(self.points) < 2:
            return cap
        ts = [p[0] for p in self.points]
        ys = [p[1] for p in self.points]
        mt, my = sum(ts) / len(ts), sum(ys) / len(ys)
        var = sum((x - mt) ** 2 for x in ts)
        slope = sum((x - mt) * (y - my) for x, y in zip(ts, ys, strict=True)) / var if var else 0.0
        if slope >= 0:
            return cap
        left = (math.log10(self.tolerance) - ys[-1]) / slope + self.patience
        return int(min(cap, max(0.0, left)))

    def seconds_for(self, t: int, rounds: int) -> float | None:
        """Seconds that ``rounds`` more rounds take at the pace of rounds 0..``t``."""
        elapsed = self.clock() - self.start
        if t <= 0 or elapsed <= 0:
            return None
        return rounds * elapsed / (t + 1)
