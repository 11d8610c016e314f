"""One-way latency and throughput of the Zenoh mesh, K node processes on loopback.

Each node is a separate process (``--worker``) with a :class:`links.mesh.zenoh_bus.ZenohBus`
built from the default loopback configuration: node 1 listens on a known port, the others
connect to it and gossip completes the mesh. Every node publishes signed ``state``
messages (``x`` of ``--dim`` numbers and its send time) at ``--rate`` Hz (0: as fast as
it can) for ``--duration`` s, and measures, for every message it receives, the one-way
delay ``t_received - t_sent`` (one host, one clock), including validation, HMAC check and
the inbox. Prints one line per K::

    python benchmarks/mesh_latency.py                  # K = 3, 6, 10 at 50 Hz, then a flood,
                                                       # then lock-step rounds for K = 6, 19
    python benchmarks/mesh_latency.py --peers 4 --rate 0 --duration 2 --lockstep

The lock-step part starts K ``tests/meshprobe.py`` peers that publish a state, wait until
they hold every other node's state of that round, and go on: a round's time there is
what the transport costs DSSPA, before any numerics.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

# the mesh probe lives beside the tests (it is not shipped)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

KEY = bytes.fromhex("00112233445566778899aabbccddeeff")


def worker(args: argparse.Namespace) -> int:
    from links.mesh.bus import MeshConfig
    from links.mesh.zenoh_bus import ZenohBus, zenoh_config

    members = frozenset(range(1, args.peers + 1))
    cfg = MeshConfig("bench", args.id, members, dim=args.dim, key=KEY, inbox_capacity=1 << 16)
    listen = [f"tcp/127.0.0.1:{args.port}"] if args.id == 1 else ["tcp/127.0.0.1:0"]
    connect = [] if args.id == 1 else [f"tcp/127.0.0.1:{args.port}"]
    lat: list[float] = []
    with ZenohBus(cfg, zenoh_config(listen=listen, connect=connect)) as bus:
        if not bus.wait_for_peers(cfg.peers, 30.0):
            print(json.dumps({"error": "peers did not join"}), flush=True)
            return 1
        time.sleep(0.5)  # let every peer's declarations settle before measuring
        x = [0.5] * args.dim
        period = 1.0 / args.rate if args.rate > 0 else 0.0
        t0 = time.monotonic()
        next_send, k = t0, 0

        def take(timeout: float) -> None:
            for env in bus.receive(timeout):
                lat.append(time.time_ns() - env.body["t_ns"])

        while time.monotonic() - t0 < args.duration:
            now = time.monotonic()
            if now >= next_send:
                bus.publish("state", k, {"x": x, "t_ns": time.time_ns()})
                k += 1
                next_send = next_send + period if period else now
            take(max(0.0, next_send - time.monotonic()) if period else 0.0)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            take(0.05)
        stats = bus.stats()
        print(
            json.dumps(
                {
                    "id": args.id,
                    "sent": stats.messages_sent,
                    "bytes_per_msg": stats.bytes_sent / max(1, stats.messages_sent),
                    "received": len(lat),
                    "overflowed": stats.inbox.overflowed,
                    "rejections": sum(bus.rejections().values()),
                    "lat_ns": sorted(lat),
                }
            ),
            flush=True,
        )
    return 0


def pct(sorted_values: list[float], q: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


def run(peers: int, rate: float, duration: float, dim: int) -> dict[str, float]:
    from links.ports import free_loopback_port

    port = free_loopback_port()
    procs = []
    try:
        for i in range(1, peers + 1):
            cmd = [sys.executable, __file__, "--worker", "--id", str(i), "--port", str(port)]
            cmd += ["--peers", str(peers), "--rate", str(rate), "--duration", str(duration)]
            cmd += ["--dim", str(dim)]
            procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True))
        reports = []
        for p in procs:
            out, _ = p.communicate(timeout=duration + 60)
            reports.append(json.loads(out.strip().splitlines()[-1]))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    if any("error" in r for r in reports):
        raise RuntimeError(f"a worker failed: {reports}")
    lat = sorted(v / 1e6 for r in reports for v in r["lat_ns"])
    sent = sum(r["sent"] for r in reports)
    expected = sent * (peers - 1)
    return {
        "peers": peers,
        "rate_hz": rate,
        "sent": sent,
        "delivered": len(lat),
        "delivery": len(lat) / expected if expected else 1.0,
        "recv_per_node_per_s": len(lat) / peers / duration,
        "bytes_per_msg": statistics.mean(r["bytes_per_msg"] for r in reports),
        "median_ms": statistics.median(lat),
        "p95_ms": pct(lat, 0.95),
        "p99_ms": pct(lat, 0.99),
        "max_ms": lat[-1],
        "overflowed": sum(r["overflowed"] for r in reports),
        "rejections": sum(r["rejections"] for r in reports),
    }


def lockstep(peers: int, rounds: int, dim: int) -> dict[str, float]:
    """K probe processes (``tests/meshprobe.py``) run lock-step rounds, signed."""
    from meshprobe import ProbeProcess

    from links.ports import free_loopback_port

    port = free_loopback_port()
    members = ",".join(str(i) for i in range(1, peers + 1))
    procs: list[ProbeProcess] = []
    t0 = time.monotonic()
    try:
        for i in range(1, peers + 1):
            where = ["--listen" if i == 1 else "--connect", f"tcp/127.0.0.1:{port}"]
            argv = ["peer", "--mission", "bench", "--id", str(i), "--members", members, *where]
            argv += ["--rounds", str(rounds), "--dim", str(dim), "--key-hex", KEY.hex()]
            procs.append(ProbeProcess([*argv, "--hold", "--join-timeout", "120"]))
        ready = [p.event("ready", 180.0) for p in procs]
        joined = time.monotonic() - t0
        for p in procs:
            p.event("rounds_done", 180.0)
        for p in procs:
            p.send("{}")
        reps = [p.event("report", 60.0) for p in procs]
    finally:
        for p in procs:
            p.stop()
    complete = all(v == list(range(rounds)) for r in reps for v in r["heard"].values())
    return {
        "joined": all(r["joined"] for r in ready),
        "start_to_all_joined_s": joined,
        "round_ms": 1000 * max(r["elapsed_s"] for r in reps) / rounds,
        "complete": complete,
        "timeouts": sum(r["round_timeouts"] for r in reps),
        "bytes_per_node_per_round": statistics.mean(r["bytes_sent"] for r in reps) / rounds,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--id", type=int, default=1, help=argparse.SUPPRESS)
    parser.add_argument("--port", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--peers", type=int, nargs="*", default=None)
    parser.add_argument("--rate", type=float, default=50.0, help="Hz per node; 0 = flood")
    parser.add_argument("--duration", type=float, default=3.0, help="seconds")
    parser.add_argument("--dim", type=int, default=57, help="length of x (19 UAVs x 3)")
    parser.add_argument(
        "--lockstep", type=int, nargs="*", default=None, help="K values for lock-step rounds"
    )
    parser.add_argument("--rounds", type=int, default=50, help="lock-step rounds")
    args = parser.parse_args()
    if args.worker:
        args.peers = args.peers[0]
        return worker(args)
    runs = [(k, args.rate) for k in (args.peers or [3, 6, 10])]
    if args.peers is None:
        runs.append((3, 0.0))
    print(
        f"# {time.strftime('%Y-%m-%d %H:%M')} loopback, dim {args.dim}, HMAC on, "
        f"{args.duration:g} s per run"
    )
    for k, rate in runs:
        r = run(k, rate, args.duration, args.dim)
        print(
            f"K={r['peers']:>2} rate={'flood' if rate == 0 else f'{rate:g} Hz':>6}  "
            f"delivered {r['delivered']}/{r['sent'] * (k - 1)} ({100 * r['delivery']:.1f} %)  "
            f"{r['recv_per_node_per_s']:.0f} msg/s/node  {r['bytes_per_msg']:.0f} B/msg  "
            f"one-way median {r['median_ms']:.2f} ms  p95 {r['p95_ms']:.2f}  "
            f"p99 {r['p99_ms']:.2f}  max {r['max_ms']:.1f} ms  "
            f"(overflow {r['overflowed']}, rejected {r['rejections']})",
            flush=True,
        )
    for k in args.lockstep if args.lockstep is not None else [6, 19]:
        r = lockstep(k, args.rounds, args.dim)
        print(
            f"lock-step K={k:>2}: processes started to all joined "
            f"{r['start_to_all_joined_s']:.2f} s, "
            f"{args.rounds} rounds at {r['round_ms']:.1f} ms/round (slowest node), "
            f"every message heard: {r['complete']}, round timeouts {r['timeouts']}, "
            f"{r['bytes_per_node_per_round']:.0f} B sent per node per round",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
