"""A small mesh peer for the tests and benchmarks (not shipped: it lives beside the tests).

``python tests/meshprobe.py peer ...`` joins a mission as one node over Zenoh, runs
``--rounds`` lock-step rounds (publish a ``state`` whose ``x`` is a known function of
sender and round, wait for every peer the link model lets it hear, or the round timeout),
exchanges a final ``status``, asks every peer for its info, and prints JSON lines on
stdout: ``{"event": "ready"}`` once all peers are alive, ``{"event": "rounds_done"}``, and
the ``{"event": "report", ...}``. With ``--hold`` it then reads one line from stdin, a
JSON object of minimum rejection counts, waits (up to ``--hold-timeout``) until its
counters reach them, and only then prints the report; ``--heartbeat S`` makes it publish
a ``status`` every S seconds meanwhile.

``python tests/meshprobe.py adversary ...`` joins as an observer, captures one message of
each member, then puts garbage, an oversized message, a wrong version, a wrong mission, a
non-member sender, forged tags (one over non-finite values) and verbatim replays
of the captured messages (state, or the status heartbeats of ``peer --hold --heartbeat``)
into the mesh, prints what it sent, and stays connected until
its stdin closes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from links.mesh.body import encode_body
from links.mesh.bus import MeshConfig
from links.mesh.linkmodel import PerfectLinks
from links.mesh.wire import MAX_MESSAGE_BYTES, WIRE_VERSION, Envelope, frame
from links.mesh.zenoh_bus import LOOPBACK_LISTEN, ZenohBus, zenoh_config
from planner.core.linkmodel import SeededLinkModel


class ProbeProcess:
    """``python tests/meshprobe.py ARGV`` as a child process with line-based JSON I/O.

    Stdout lines are parsed as JSON events by a reader thread; stderr is kept for error
    messages. Use as a context manager: on exit the child is killed (by its own handle)
    if it is still running.
    """

    def __init__(self, argv: Sequence[str], *, python: str = sys.executable) -> None:
        self.argv = list(argv)
        self.proc = subprocess.Popen(
            [python, str(Path(__file__).resolve()), *self.argv],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.pid = self.proc.pid
        self._events: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self._stderr: list[str] = []
        self._readers = [
            threading.Thread(target=self._read_out, daemon=True),
            threading.Thread(target=self._read_err, daemon=True),
        ]
        for t in self._readers:
            t.start()

    def _read_out(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                self._events.put(json.loads(line))
            except ValueError:
                self._events.put({"event": "unparsed", "line": line})
        self._events.put(None)

    def _read_err(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self._stderr.append(line)

    @property
    def stderr(self) -> str:
        return "".join(self._stderr)

    def event(self, name: str, timeout: float) -> dict[str, Any]:
        """The next stdout event called ``name`` (earlier other events are skipped)."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            try:
                ev = self._events.get(timeout=max(left, 0.0))
            except queue.Empty:
                raise TimeoutError(
                    f"no {name!r} event from {self.argv} in {timeout} s; stderr:\n{self.stderr}"
                ) from None
            if ev is None:
                self._events.put(None)
                raise EOFError(f"{self.argv} ended before {name!r}; stderr:\n{self.stderr}")
            if ev.get("event") == name:
                return ev

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line.rstrip("\n") + "\n")
        self.proc.stdin.flush()

    def close_stdin(self) -> None:
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            self.proc.stdin.close()

    def wait(self, timeout: float) -> int:
        return self.proc.wait(timeout)

    def stop(self) -> None:
        """Close stdin, give the child a moment, then kill it (this child only)."""
        self.close_stdin()
        try:
            self.proc.wait(5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5.0)
        for t in self._readers:  # they end at EOF, now that the child is gone
            t.join(5.0)
        for pipe in (self.proc.stdout, self.proc.stderr):
            if pipe is not None:
                pipe.close()

    def __enter__(self) -> ProbeProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def probe_vector(sender: int, round: int, dim: int) -> list[float]:
    """The ``x`` a probe sends: ``x_j = sender + round/1000 + j``."""
    return [sender + round / 1000 + j for j in range(dim)]


def _emit(obj: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(obj, sort_keys=True) + "\n")
    sys.stdout.flush()


def _members(text: str) -> frozenset[int]:
    return frozenset(int(t) for t in text.split(",") if t)


def _zconf(args: argparse.Namespace):
    return zenoh_config(
        listen=args.listen or [LOOPBACK_LISTEN],
        connect=args.connect or [],
        config_file=args.zenoh_config,
    )


def run_peer(args: argparse.Namespace) -> int:
    members = _members(args.members)
    me = args.id
    model = SeededLinkModel(args.seed, args.p_drop) if args.p_drop > 0 else PerfectLinks()
    cfg = MeshConfig(
        args.mission,
        me,
        members,
        dim=args.dim,
        key=bytes.fromhex(args.key_hex) if args.key_hex else None,
        link_model=model if args.p_drop > 0 else None,
    )
    peers = sorted(cfg.peers)
    heard: dict[int, set[int]] = {p: set() for p in peers}
    x_errors = 0
    done: set[int] = set()

    def record(env: Envelope) -> None:
        nonlocal x_errors
        if env.kind == "state":
            heard[env.sender].add(env.round)
            if env.x != probe_vector(env.sender, env.round, args.dim):
                x_errors += 1
        elif env.kind == "status" and env.body.get("done"):
            done.add(env.sender)

    with ZenohBus(cfg, _zconf(args)) as bus:
        bus.set_info({"id": me, "pid": os.getpid(), "role": "probe"})
        joined = bus.wait_for_peers(peers, args.join_timeout)
        _emit({"event": "ready", "id": me, "joined": joined, "pid": os.getpid()})
        t0 = time.monotonic()
        timeouts = 0
        for k in range(args.rounds):
            bus.publish("state", k, {"x": probe_vector(me, k, args.dim)})
            want = [p for p in peers if model.accepts(p, me, k)]
            deadline = time.monotonic() + args.round_timeout
            while not all(k in heard[p] for p in want):
                left = deadline - time.monotonic()
                if left <= 0:
                    timeouts += 1
                    break
                for env in bus.receive(left):
                    record(env)
            if args.round_period > 0:
                time.sleep(args.round_period)
        elapsed = time.monotonic() - t0
        final = args.rounds
        bus.publish("status", final, {"done": True})
        want_done = {p for p in peers if model.accepts(p, me, final)}
        deadline = time.monotonic() + args.join_timeout
        while not want_done <= done and time.monotonic() < deadline:
            for env in bus.receive(deadline - time.monotonic()):
                record(env)
        info = {}
        for p in sorted(want_done):
            try:
                info[str(p)] = bus.get_info(p, timeout=2.0)
            except Exception as exc:
                info[str(p)] = {"error": str(exc)}
        _emit({"event": "rounds_done", "id": me})
        if args.hold:
            lines: queue.Queue[str] = queue.Queue()
            threading.Thread(target=lambda: lines.put(sys.stdin.readline()), daemon=True).start()
            expect: dict[str, int] | None = None
            deadline = None
            beat = 0.0
            while deadline is None or time.monotonic() < deadline:
                if args.heartbeat > 0 and time.monotonic() >= beat:
                    bus.publish("status", final, {"holding": True})
                    beat = time.monotonic() + args.heartbeat
                for env in bus.receive(0.05):
                    record(env)
                if expect is None:
                    try:
                        line = lines.get_nowait()
                    except queue.Empty:
                        continue
                    expect = json.loads(line) if line.strip() else {}
                    deadline = time.monotonic() + args.hold_timeout
                got = bus.rejections()
                if all(got.get(r, 0) >= n for r, n in expect.items()):
                    break
        for env in bus.receive(0.0):
            record(env)
        stats = bus.stats()
        _emit(
            {
                "event": "report",
                "id": me,
                "rounds": args.rounds,
                "round_timeouts": timeouts,
                "elapsed_s": elapsed,
                "heard": {str(p): sorted(r) for p, r in heard.items()},
                "x_errors": x_errors,
                "done_from": sorted(done),
                "info": info,
                "alive": sorted(bus.alive()),
                "rejections": bus.rejections(),
                "sent": stats.messages_sent,
                "bytes_sent": stats.bytes_sent,
                "accepted": stats.inbox.accepted,
                "zid": bus.zid,
            }
        )
    return 0


def _forge(key: bytes | None = None, body: dict[str, Any] | bytes = b"", **over: Any) -> bytes:
    """A message built by hand: a state of ``over`` (header fields), tagged with ``key``;
    ``body`` is a dict to encode or the body's bytes as they go on the wire."""
    fields: dict[str, Any] = {"round": 0, "seq": time.time_ns() // 1000, "kind": "state"}
    fields.update(over)
    data = body if isinstance(body, bytes) else encode_body(body)
    return frame(body=data, key=key, **fields)


def _inf_body(dim: int) -> bytes:
    """A state body whose x is all infinities (encode_body would refuse to make it)."""
    text = b'{"x":{"$f":[0,%d]}}' % dim
    return struct.pack(">I", len(text)) + text + struct.pack(f"<{dim}d", *[math.inf] * dim)


def run_adversary(args: argparse.Namespace) -> int:
    members = _members(args.members)
    cfg = MeshConfig(args.mission, args.id, members, observer=True)
    with ZenohBus(cfg, _zconf(args)) as bus:
        joined = bus.wait_for_peers(members, args.join_timeout)
        captured: dict[int, Envelope] = {}
        deadline = time.monotonic() + args.join_timeout
        while len(captured) < len(members) and time.monotonic() < deadline:
            for env in bus.receive(0.1):
                if env.kind in ("state", "status"):
                    captured.setdefault(env.sender, env)
        victim = min(members)
        key = bus.keys.key("state", victim)
        dim = args.dim
        x = {"x": [0.0] * dim}
        wrong_key = b"not-the-mission-key!"
        mine = {"mission": args.mission, "sender": victim, "body": x}
        shots: list[tuple[str, str, bytes]] = [
            ("garbage", key, b"\xff\xfe\x00 not json"),
            ("garbage", key, b"[1, 2, 3]"),
            ("garbage", key, b'{"v": 1, "hello": 2}'),
            ("garbage", bus.keys.prefix + "/nonsense", b"{}"),
            ("oversized", key, b"PX" + b"\x00" * (MAX_MESSAGE_BYTES + 1)),
            ("wrong_version", key, _forge(wrong_key, version=WIRE_VERSION + 1, **mine)),
            ("wrong_mission", key, _forge(wrong_key, **{**mine, "mission": "other-mission"})),
            (
                "non_member",
                bus.keys.prefix + "/state/77",
                _forge(wrong_key, **{**mine, "sender": 77}),
            ),
            ("forged", key, _forge(wrong_key, **mine)),
            ("forged", key, _forge(None, **mine)),
            ("forged", key, _forge(None, **{**mine, "body": _inf_body(dim)})),
        ]
        replayed_senders = []
        for sender, env in sorted(captured.items()):
            shots.append(("replayed", bus.keys.key(env.kind, sender), env.raw))
            replayed_senders.append(sender)
        injected: dict[str, int] = {}
        for reason, k, payload in shots:
            bus.put_raw(k, payload)
            injected[reason] = injected.get(reason, 0) + 1
        _emit(
            {
                "event": "injected",
                "joined": joined,
                "injected": injected,
                "replayed_senders": replayed_senders,
            }
        )
        sys.stdin.read()  # stay connected until told to go
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python tests/meshprobe.py", description=__doc__)
    sub = parser.add_subparsers(dest="role", required=True)
    for role in ("peer", "adversary"):
        p = sub.add_parser(role)
        p.add_argument("--mission", required=True)
        p.add_argument("--id", type=int, required=True)
        p.add_argument("--members", required=True, help="comma-separated node ids")
        p.add_argument("--listen", action="append", help="endpoint (repeatable)")
        p.add_argument("--connect", action="append", help="endpoint (repeatable)")
        p.add_argument("--zenoh-config", help="JSON5 Zenoh configuration file")
        p.add_argument("--dim", type=int, default=3)
        p.add_argument("--join-timeout", type=float, default=20.0)
        if role == "peer":
            p.add_argument("--rounds", type=int, default=10)
            p.add_argument("--round-timeout", type=float, default=2.0)
            p.add_argument("--round-period", type=float, default=0.0)
            p.add_argument("--key-hex", default="")
            p.add_argument("--seed", type=int, default=0)
            p.add_argument("--p-drop", type=float, default=0.0)
            p.add_argument("--hold", action="store_true")
            p.add_argument("--hold-timeout", type=float, default=15.0)
            p.add_argument(
                "--heartbeat", type=float, default=0.0, help="status period while holding, s"
            )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_peer(args) if args.role == "peer" else run_adversary(args)


if __name__ == "__main__":
    sys.exit(main())
