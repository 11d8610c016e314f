"""Child processes an application starts: stdout piped, stderr to a log file, stopped
only through their own PID.

On Linux a child is also told to end (SIGTERM, ``PR_SET_PDEATHSIG``) when the thread that
started it dies, so that a demo killed with SIGKILL leaves no node or mock vehicle
running. :func:`stop_all` stops many children at once: every one is signalled first, then
each is waited for within one shared grace period.
"""

from __future__ import annotations

import contextlib
import os
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path

PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal a child gets when its parent thread dies."""


def _die_with_parent() -> Callable[[], None] | None:
    """A ``preexec_fn`` asking the kernel for SIGTERM when the parent dies (Linux)."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None

    prctl = libc.prctl  # resolved before the fork: the child only makes the call
    prctl.restype = ctypes.c_int
    sig = int(signal.SIGTERM)

    def preexec() -> None:
        prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0)

    return preexec


class ChildProcess:
    """A child process this application started, stopped only through its own PID."""

    def __init__(self, name: str, cmd: list[str], log_path: Path, env: dict[str, str]) -> None:
        self.name = name
        self.log_path = log_path
        self._terminated = False
        self._log = log_path.open("w", encoding="utf-8")
        self.popen = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=self._log,
            stdin=subprocess.DEVNULL,
            text=True,
            env=env,
            # one async-signal-safe syscall (prctl), no lock, no import: safe with threads
            preexec_fn=_die_with_parent(),  # noqa: PLW1509
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def readline(self, timeout: float) -> str | None:
        """First stdout line within ``timeout`` s (used for the mock's address)."""
        assert self.popen.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(self.popen.stdout, selectors.EVENT_READ)
        try:
            if sel.select(timeout):
                return self.popen.stdout.readline()
            return None
        finally:
            sel.close()

    def terminate(self) -> None:
        """SIGTERM now, once, if it still runs (:meth:`stop` collects it): a second one
        could land while the child is already ending, where it is fatal."""
        if not self._terminated and self.popen.poll() is None:
            self._terminated = True
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGTERM)

    def stop(self, grace: float) -> int | None:
        """SIGTERM, then SIGKILL after ``grace`` s; close the log and the pipe.

        Returns the exit code (negative: the signal that ended it)."""
        if self.popen.poll() is None:
            self.terminate()
            try:
                self.popen.wait(grace)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self.pid, signal.SIGKILL)
                self.popen.wait(5.0)
        self._log.close()
        if self.popen.stdout is not None:
            self.popen.stdout.close()
        return self.popen.returncode

    def kill(self) -> None:
        """SIGKILL now (the fault demo); :meth:`stop` still collects it."""
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.pid, signal.SIGKILL)


def stop_all(children: Iterable[ChildProcess], grace: float) -> list[int | None]:
    """Stop every child: SIGTERM to all at once, then wait for each until one shared
    ``grace`` s deadline (SIGKILL past it). The exit codes, in order."""
    children = list(children)
    for child in children:
        child.terminate()
    deadline = time.monotonic() + grace
    return [c.stop(max(0.0, deadline - time.monotonic())) for c in children]
