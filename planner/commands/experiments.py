"""parallax experiments [--out DIR] [--quick]: the paper's experiments, figures and report.

Writes DIR/experiments.md and DIR/figures/*.png into a folder of their own
(parallax-experiments/ in the current directory unless --out says otherwise); the
repository's docs are regenerated with --out docs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from planner.apps.terminal import LiveStatus, eta_text
from planner.errors import ScenarioError

# planner.apps.experiments (matplotlib, the simulator) is imported when the command runs,
# so that ``parallax --help`` stays light.
EXPERIMENT_NUMBERS = (1, 2, 3)
DEFAULT_OUT = Path("parallax-experiments")
CASES_PER_EXPERIMENT = 6
"""Objectives (paper, crlb) × bearing errors (0.01, 0.02, 0.05 rad): the cases each runs."""
UAVS = {1: 6, 2: 9, 3: 19}
"""UAVs of each experiment: a case's time grows with them (its share of the estimate)."""


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        metavar="DIR",
        help="output directory: DIR/experiments.md and DIR/figures/*.png "
        f"(default: {DEFAULT_OUT}/; the repository's docs: --out docs)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="fewer rounds, iterations and reference starts (for tests and a first look)",
    )
    p.add_argument(
        "--experiment",
        type=int,
        action="append",
        choices=EXPERIMENT_NUMBERS,
        metavar="N",
        help="run only experiment N (1, 2 or 3; repeatable; default: all three)",
    )
    p.add_argument(
        "--scenarios",
        type=Path,
        default=None,
        metavar="DIR",
        help="directory holding paper-exp{1,2,3}.toml (default: the repository's "
        "sitl_configs/scenarios)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of PSO, MA and the reference starts")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from planner.apps import experiments as ex

    numbers = tuple(sorted(set(args.experiment or EXPERIMENT_NUMBERS)))
    if args.out.exists() and not args.out.is_dir():
        raise ScenarioError("--out", f"{args.out} exists and is not a directory")
    progress = CaseProgress(numbers, LiveStatus(sys.stderr))
    try:
        results, paths = ex.run_experiments(
            args.out,
            numbers=numbers,
            quick=args.quick,
            scenario_dir=args.scenarios or ex.DEFAULT_SCENARIOS,
            seed=args.seed,
            progress=progress,
        )
    finally:
        progress.status.close()
    for res in results:
        for (obj, sigma), case in res.cases.items():
            d, r = case.runs["DSSPA"], case.runs["reference"]
            print(
                f"experiment {res.number} {obj:5s} σ={sigma:<5g} DSSPA {d.status}: "
                f"{d.iterations} rounds, GDOP {d.gdop_m:.2f} m "
                f"(reference {r.gdop_m:.2f} m, {100 * (d.gdop_m / r.gdop_m - 1):+.3f} %)"
            )
    for p in paths:
        print(f"wrote {p}")
    return 0


class CaseProgress:
    """``progress(message)`` for :func:`planner.apps.experiments.run_experiments`: the
    case that starts, how many are done and the time left, estimated from the time per
    UAV of the cases done so far."""

    def __init__(self, numbers: tuple[int, ...], status: LiveStatus) -> None:
        self.weights = [UAVS[n] for n in numbers for _ in range(CASES_PER_EXPERIMENT)]
        self.status = status
        self.done = -1
        self.start = time.perf_counter()

    def __call__(self, message: str) -> None:
        self.done = min(self.done + 1, len(self.weights) - 1)
        elapsed = time.perf_counter() - self.start
        total = len(self.weights)
        spent = sum(self.weights[: self.done])
        left = None if spent == 0 else elapsed / spent * sum(self.weights[self.done :])
        self.status.show(
            f"case {self.done + 1}/{total}: {message} [{elapsed:.0f} s, {eta_text(left)}]",
            fraction=spent / sum(self.weights),
        )
