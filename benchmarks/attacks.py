"""Attacks on a formation of real ``parallax node`` processes: commit time and memory.

    .venv/bin/python benchmarks/attacks.py [--scenario altitude-exp2] [--flood-s 10]

Each run starts one node process per UAV on loopback Zenoh with a fresh mission key
(as ``parallax swarm`` does), paced at ``--round-period`` so that an attack lands
mid-run; an outsider without the key (``tests/attacker.py``) acts once every node is at
round 3. Runs: ``clean``; ``flood`` (1 MiB messages, or ``--flood-bytes``, on every
member's state key, 20 a second for ``--flood-s`` seconds); ``deep`` (2000 messages of
JSON nested 500 deep, as the old envelope and as unsigned frames); ``token`` (UAV
``--victim`` killed with SIGKILL and its liveliness token declared by the outsider at
once; ``kill``, the same without the token, is what to compare it with). Printed per run:
commit time (the slowest node's join → commit), whether every plan is the clean run's
bit for bit (``token``: the survivors agree on a plan without the victim), the largest
RSS growth of a node from round 3 to 2 s after the last commit, and the rejects counted.
A script, not a timed test; docs/benchmarks.md records its output.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from attacker import Outsider
from nodeharness import SCENARIOS, NodeFormation


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def one_run(kind: str, args: argparse.Namespace, workdir: Path) -> dict:
    path = SCENARIOS / f"{args.scenario}.toml"
    extra = ["--round-period", str(args.round_period), "--peer-timeout", "2"]
    with NodeFormation(path, workdir, key_hex=os.urandom(32).hex(), extra=extra) as form:
        ids = form.scenario.uav_ids
        started = form.wait(
            lambda o: all(o.statuses.get(i, {}).get("round", -1) >= 3 for i in ids), 180.0
        )
        assert started, form.logs()
        before = {i: rss_mb(form.procs[i].pid) for i in ids}
        alive = list(ids)
        bad = Outsider(form.scenario.name, ids, [f"tcp/127.0.0.1:{p}" for p in form.ports.values()])
        try:
            if kind == "flood":
                bad.flood_oversized(args.flood_s, size=args.flood_bytes)
            elif kind == "deep":
                bad.deep(2000)
            elif kind in ("kill", "token"):
                os.kill(form.procs[args.victim].pid, signal.SIGKILL)
                if kind == "token":
                    bad.fake_token(args.victim)
                form.exit_codes[args.victim] = form.procs[args.victim].stop(5.0)
                alive = [i for i in ids if i != args.victim]
            done = form.wait(lambda o: form.all_phase(("committed",), alive), 600.0)
            assert done, form.logs()
            time.sleep(2.0)
            after = {i: rss_mb(form.procs[i].pid) for i in alive}
        finally:
            bad.close()
        st = form.observer.statuses
        commit_s = max(st[i]["commit_s"] for i in alive)
        rejects: dict[str, int] = {}
        for i in alive:
            for k, v in st[i]["rejected"].items():
                if v and k != "dropped_by_link_model":
                    rejects[k] = rejects.get(k, 0) + v
        plans = {i: form.plan(i) for i in alive}
        growth = max(after[i] - before[i] for i in alive)
        return {
            "run": kind,
            "commit_s": commit_s,
            "plans": {json.dumps(p["x"]) for p in plans.values()},
            "members": {tuple(p["members"]) for p in plans.values()},
            "rss_before_mb": max(before.values()),
            "rss_growth_mb": growth,
            "rejects": rejects,
            "sent": bad.sent,
        }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--scenario", default="altitude-exp2")
    p.add_argument("--round-period", type=float, default=0.5)
    p.add_argument("--flood-s", type=float, default=10.0)
    p.add_argument("--flood-bytes", type=int, default=1 << 20)
    p.add_argument("--victim", type=int, default=6)
    p.add_argument("--runs", nargs="+", default=["clean", "flood", "deep", "kill", "token"])
    args = p.parse_args()
    results = []
    with tempfile.TemporaryDirectory(prefix="parallax-attacks-") as tmp:
        for kind in args.runs:
            results.append(one_run(kind, args, Path(tmp) / kind))
            r = results[-1]
            print(f"{kind}: done in commit {r['commit_s']:.1f} s", file=sys.stderr, flush=True)
    clean = next((r for r in results if r["run"] == "clean"), None)
    print(
        f"{args.scenario}, round period {args.round_period} s,"
        f" flood {args.flood_bytes} B x 20/s for {args.flood_s} s"
    )
    print(
        "| run | commit (s) | × clean | plan | RSS at round 3 (MB) | RSS growth, worst node (MB)"
        " | outsider's messages | rejects counted (all nodes) |"
    )
    print("| --- | ---: | ---: | --- | ---: | ---: | ---: | --- |")
    for r in results:
        ratio = "" if clean is None else f"{r['commit_s'] / clean['commit_s']:.2f}"
        if len(r["plans"]) != 1:
            same = "nodes disagree"
        elif clean is not None and r["plans"] == clean["plans"]:
            same = "the clean plan, bit for bit"
        else:
            same = f"one plan, members {sorted(next(iter(r['members'])))}"
        rej = ", ".join(f"{k} {v}" for k, v in sorted(r["rejects"].items())) or "none"
        print(
            f"| {r['run']} | {r['commit_s']:.1f} | {ratio} | {same} | {r['rss_before_mb']:.0f}"
            f" | {r['rss_growth_mb']:+.1f} | {r['sent']} | {rej} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
