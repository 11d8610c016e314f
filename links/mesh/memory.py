"""An in-memory mesh with injectable loss, delay and partitions, for tests without sockets.

Messages travel as the same wire bytes as over Zenoh and are validated by the same
:class:`~links.mesh.inbox.Inbox`, so only the transport differs::

    net = MemoryNetwork(seed=1)
    with net, net.attach(cfg_a) as a, net.attach(cfg_b) as b:
        net.set_loss(1, 2, 0.3)          # 30 % of 1 → 2 lost, 2 → 1 untouched
        net.set_delay(0.01)              # 10 ms on every link
        net.partition({1}, {2, 3})       # 1 cannot reach 2 or 3 and vice versa
        net.heal()

Transport loss here is random per message (seeded ``random.Random``); it is independent
of, and applied before, the deterministic per-round link model of the receiver. Delayed
messages keep their order per directed link (a later message is never delivered before an
earlier one on the same link). Partitions also hide liveliness, as a broken Zenoh session
would.
"""

from __future__ import annotations

import heapq
import itertools
import random
import threading
import time
from collections.abc import Callable, Iterable

from links.mesh.bus import Bus, ClosesOnExit, MeshConfig
from links.mesh.errors import MeshConfigError, MeshTimeoutError


class MemoryNetwork(ClosesOnExit):
    """The shared medium of several :class:`MemoryBus` nodes of one process.

    Args:
        seed: seed of the per-message loss draws.
        delay_s: default one-way delay of every link, in seconds.
    """

    def __init__(self, *, seed: int = 0, delay_s: float = 0.0) -> None:
        self._lock = threading.Condition()
        self._rng = random.Random(seed)
        self._buses: dict[int, MemoryBus] = {}
        self._loss: dict[tuple[int, int] | None, float] = {None: 0.0}
        self._delay: dict[tuple[int, int] | None, float] = {None: delay_s}
        self._groups: list[frozenset[int]] | None = None
        self._heap: list[tuple[float, int, int, str, bytes]] = []
        self._last_due: dict[tuple[int, int], float] = {}
        self._counter = itertools.count()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="memory-mesh", daemon=True)
        self._thread.start()

    # -- faults ---------------------------------------------------------------------

    def set_loss(self, sender: int | None, receiver: int | None, p: float) -> None:
        """Lose a fraction ``p`` of messages ``sender → receiver`` (None, None: every link)."""
        if not 0.0 <= p <= 1.0:
            raise MeshConfigError("loss", f"{p!r} not in [0, 1]")
        self._set_link(self._loss, sender, receiver, p, "loss")

    def set_delay(
        self, delay_s: float, sender: int | None = None, receiver: int | None = None
    ) -> None:
        """One-way delay in seconds of ``sender → receiver`` (default: every link)."""
        if delay_s < 0:
            raise MeshConfigError("delay_s", "must be >= 0")
        self._set_link(self._delay, sender, receiver, delay_s, "delay")

    def _set_link(
        self,
        table: dict[tuple[int, int] | None, float],
        sender: int | None,
        receiver: int | None,
        value: float,
        field: str,
    ) -> None:
        """``table[(sender, receiver)] = value``; both None sets the default (key None)."""
        if (sender is None) != (receiver is None):
            raise MeshConfigError(field, "give both sender and receiver, or neither")
        key = None if sender is None or receiver is None else (sender, receiver)
        with self._lock:
            table[key] = value

    def _link(self, table: dict[tuple[int, int] | None, float], a: int, b: int) -> float:
        """The value of ``a → b`` in ``table``, or its default."""
        return table.get((a, b), table[None])

    def partition(self, *groups: Iterable[int]) -> None:
        """Split the network: nodes hear each other only within one group.

        A node in no group is isolated.
        """
        with self._lock:
            self._groups = [frozenset(g) for g in groups]
        self._refresh_liveliness()

    def heal(self) -> None:
        """Remove the partition."""
        with self._lock:
            self._groups = None
        self._refresh_liveliness()

    def reachable(self, a: int, b: int) -> bool:
        with self._lock:
            return self._reachable(a, b)

    def _reachable(self, a: int, b: int) -> bool:
        if self._groups is None:
            return True
        return any(a in g and b in g for g in self._groups)

    # -- wiring ---------------------------------------------------------------------

    def attach(self, config: MeshConfig) -> MemoryBus:
        """Join a node to the network; its id must be unused."""
        with self._lock:
            if self._closed:
                raise MeshConfigError("network", "closed")
            if config.node_id in self._buses:
                raise MeshConfigError("node_id", f"{config.node_id} already attached")
            bus = MemoryBus(self, config)
            self._buses[config.node_id] = bus
        self._refresh_liveliness()
        return bus

    def _detach(self, node_id: int) -> None:
        with self._lock:
            self._buses.pop(node_id, None)
        self._refresh_liveliness()

    def _refresh_liveliness(self) -> None:
        with self._lock:
            buses = dict(self._buses)
            pairs = [(i, j, self._reachable(i, j)) for i in buses for j in buses if i != j]
        for b in buses.values():
            for j in b.config.members:
                if j not in buses and j != b.config.node_id:
                    b._set_alive(j, False)
        for i, j, up in pairs:
            if not buses[j].config.observer:
                buses[i]._set_alive(j, up)

    def put_sensor(self, key: str, payload: bytes) -> None:
        """A sensor driver's put on ``key``: every bus subscribed to it gets the payload."""
        with self._lock:
            targets = [cb for b in self._buses.values() for k, cb in b._sensors if k == key]
        for cb in targets:
            cb(payload)

    def inject(self, key: str, payload: bytes, *, sender: int | None = None) -> None:
        """Deliver raw bytes to every node (as an outsider would put them on ``key``)."""
        with self._lock:
            targets = [b for i, b in self._buses.items() if i != sender]
        for b in targets:
            b.inbox.offer(payload, key)

    def _send(self, sender: int, key: str, payload: bytes) -> None:
        now = time.monotonic()
        immediate = []
        with self._lock:
            for rid, bus in self._buses.items():
                if rid == sender or not self._reachable(sender, rid):
                    continue
                link = (sender, rid)
                if self._rng.random() < self._link(self._loss, *link):
                    continue
                delay = self._link(self._delay, *link)
                if delay <= 0 and link not in self._last_due:
                    immediate.append(bus)
                    continue
                due = max(now + delay, self._last_due.get(link, 0.0))
                self._last_due[link] = due
                heapq.heappush(self._heap, (due, next(self._counter), rid, key, payload))
                self._lock.notify_all()
        for bus in immediate:
            bus.inbox.offer(payload, key)

    def _run(self) -> None:
        while True:
            with self._lock:
                while not self._closed and (not self._heap or self._heap[0][0] > time.monotonic()):
                    timeout = self._heap[0][0] - time.monotonic() if self._heap else None
                    self._lock.wait(timeout)
                if self._closed:
                    return
                _, _, rid, key, payload = heapq.heappop(self._heap)
                bus = self._buses.get(rid)
            if bus is not None:
                bus.inbox.offer(payload, key)

    def _ask(self, asker: int, peer: int, timeout: float) -> list[tuple[str, bytes]]:
        with self._lock:
            bus = self._buses.get(peer)
            up = bus is not None and self._reachable(asker, peer)
            lost = up and (
                self._rng.random() < self._link(self._loss, asker, peer)
                or self._rng.random() < self._link(self._loss, peer, asker)
            )
            rtt = self._link(self._delay, asker, peer) + self._link(self._delay, peer, asker)
        if not up or lost or rtt > timeout or bus is None:
            time.sleep(timeout)
            return []
        time.sleep(rtt)
        return [(bus.keys.key("info", peer), bus._info_reply())]

    def close(self) -> None:
        """Stop the delivery thread and close every attached bus."""
        with self._lock:
            self._closed = True
            self._lock.notify_all()
            buses = list(self._buses.values())
        for b in buses:
            b.close()
        self._thread.join(timeout=5.0)


class MemoryBus(Bus):
    """A node on a :class:`MemoryNetwork`; create it with :meth:`MemoryNetwork.attach`."""

    def __init__(self, network: MemoryNetwork, config: MeshConfig) -> None:
        super().__init__(config)
        self._network = network
        self._sensors: list[tuple[str, Callable[[bytes], None]]] = []

    def subscribe_sensor(self, key: str, callback: Callable[[bytes], None]) -> None:
        """See :meth:`Bus.subscribe_sensor` (fed by :meth:`MemoryNetwork.put_sensor`)."""
        self._sensors.append((key, callback))

    def _transmit(self, kind: str, key: str, payload: bytes) -> None:
        self._network._send(self.config.node_id, key, payload)

    def _query_info(self, peer: int, timeout: float) -> list[tuple[str, bytes]]:
        if peer == self.config.node_id:
            raise MeshTimeoutError("a node does not ask itself")
        return self._network._ask(self.config.node_id, peer, timeout)

    def _shutdown(self) -> None:
        self._network._detach(self.config.node_id)
