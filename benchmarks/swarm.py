"""Figures of the local formation demo: real node processes, Zenoh on loopback, mock vehicles.

    .venv/bin/python benchmarks/swarm.py [--scenarios paper-exp1 paper-exp2 paper-exp3]
                                         [--repeat N] [--link-loss P]

For each scenario (6, 9 and 19 UAVs by default) it runs ``parallax swarm``'s engine and
prints: time from all nodes joined to all plans committed, rounds to commit, messages and
bytes each node sent per round, the whole run's wall time (process start-up, mission
uploads and shutdown included), the CPU time of every process the run started (``CPU s``:
its nodes and mock vehicles, start-up imports included; medians), whether every run's
committed plan equals, bit for bit, the one ``parallax plan`` commits in process for the
same flags (``same``), and the machine's 1-minute load average during the runs
(``load``: the mean of its value at each run's end). The machine is shared and noisy:
read medians, not single runs (the run-by-run times are printed after the table).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
from pathlib import Path

from planner.apps.swarm import SwarmOptions, run_swarm
from planner.runtime.simulate import run_scenario
from planner.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--scenarios", nargs="+", default=["paper-exp1", "paper-exp2", "paper-exp3"]
    )
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--link-loss", type=float, default=None)
    parser.add_argument("--objective", choices=("paper", "crlb"), default=None)
    args = parser.parse_args(argv)
    print("per node per round: sent messages/bytes, received messages/bytes, decoded messages")
    print(
        f"{'scenario':<12} {'UAVs':>4} {'runs':>4} {'joined→committed s':>19} "
        f"{'rounds':>6} {'sent':>10} {'received':>14} {'decoded':>7} {'wall s':>7} {'CPU s':>6} "
        "same load"
    )
    failures = 0
    per_run: list[str] = []
    for name in args.scenarios:
        path = ROOT / "sitl_configs" / "scenarios" / f"{name}.toml"
        j2c, rounds, msgs, nbytes, walls, n = [], [], [], [], [], 0
        rmsgs, rbytes, decoded, same, loads, cpus = [], [], [], [], [], []
        expected = run_scenario(
            load_scenario(path), objective=args.objective, link_loss=args.link_loss, record=False
        ).result.x
        assert expected is not None
        for _ in range(args.repeat):
            before = _children_cpu_s()
            res = run_swarm(
                path,
                SwarmOptions(link_loss=args.link_loss, objective=args.objective),
                show=lambda _line: None,
            )
            n = len(res.vehicles)
            cpu = _children_cpu_s() - before
            loads.append(os.getloadavg()[0])
            if not res.ok:
                failures += 1
                print(f"{name}: run failed: {res.message} ({res.workdir})", file=sys.stderr)
                continue
            j2c.append(res.timings["joined_to_committed_s"])
            rounds.append(res.timings["commit_rounds"])
            msgs.append(res.traffic["messages_per_node_per_round"])
            nbytes.append(res.traffic["bytes_per_node_per_round"])
            walls.append(res.timings["wall_s"])
            cpus.append(cpu)
            rmsgs.append(res.traffic["received_messages_per_node_per_round"])
            rbytes.append(res.traffic["received_bytes_per_node_per_round"])
            decoded.append(res.traffic["decoded_messages_per_node_per_round"])
            same.append(res.plan is not None and res.plan["x"] == [float(v) for v in expected])
        if not j2c:
            continue
        spread = f"{statistics.median(j2c):.2f} ({min(j2c):.2f}–{max(j2c):.2f})"
        med = statistics.median
        sent = f"{med(msgs):.2f}/{med(nbytes):.0f}"
        got = f"{med(rmsgs):.1f}/{med(rbytes):.0f}"
        print(
            f"{name:<12} {n:>4} {len(j2c):>4} {spread:>19} {med(rounds):>6.0f} "
            f"{sent:>10} {got:>14} {med(decoded):>7.1f} {med(walls):>7.1f} {med(cpus):>6.1f} "
            f"{'yes' if all(same) else 'NO':<4} {statistics.mean(loads):.0f}"
        )
        per_run.append(f"{name}: {' '.join(f'{v:.2f}' for v in j2c)}")
    print("joined→committed s, run by run:", *per_run, sep="\n  ")
    return 1 if failures else 0


def _children_cpu_s() -> float:
    """User + system CPU seconds of this process's children that have ended."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


if __name__ == "__main__":
    sys.exit(main())
