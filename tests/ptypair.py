"""A null-modem cable in software: two pseudo-terminals whose masters are joined.

``os.openpty`` gives a master and a slave; whatever is written to one pair's master
reaches the other pair's master here, so each slave (``/dev/pts/N``, a real tty that
pyserial and MAVSDK open like a UART) hears what the other slave sends. Only Python's
``pty``/``os`` is used (no socat).
"""

from __future__ import annotations

import os
import select
import termios
import threading
import tty
from types import TracebackType


class PtyPair:
    """Two linked serial devices: :attr:`a` and :attr:`b` (paths). A context manager;
    the relay thread stops and every descriptor closes on exit."""

    def __init__(self) -> None:
        self._fds: list[int] = []
        masters, self.paths = [], []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave, termios.TCSANOW)
            masters.append(master)
            self._fds += [master, slave]  # keep the slave open so the master never EOFs
            self.paths.append(os.ttyname(slave))
        self._masters = masters
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        self._thread = threading.Thread(target=self._relay, name="pty-relay", daemon=True)
        self.bytes_relayed = 0

    @property
    def a(self) -> str:
        return self.paths[0]

    @property
    def b(self) -> str:
        return self.paths[1]

    def _relay(self) -> None:
        one, two = self._masters
        peer = {one: two, two: one}
        while not self._stop.is_set():
            ready, _, _ = select.select([one, two, self._wake_r], [], [], 1.0)
            for fd in ready:
                if fd == self._wake_r:
                    return
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    return
                os.write(peer[fd], data)
                self.bytes_relayed += len(data)

    def __enter__(self) -> PtyPair:
        self._thread.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._stop.set()
        os.write(self._wake_w, b"x")
        self._thread.join(5.0)
        for fd in (*self._fds, self._wake_r, self._wake_w):
            os.close(fd)
