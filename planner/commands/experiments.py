"""``parallax experiments [--out DIR] [--quick]``: the paper's experiments, figures and report."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# planner.apps.experiments (matplotlib, the simulator) is imported when the command runs,
# so that ``parallax --help`` stays light.
EXPERIMENT_NUMBERS = (1, 2, 3)


def configure(p: argparse.ArgumentParser) -> None:
    p.description = __doc__
    p.add_argument(
        "--out",
        type=Path,
        default=Path("docs"),
        metavar="DIR",
        help="output directory: DIR/experiments.md and DIR/figures/*.png (default: docs)",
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
    start = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"[{time.perf_counter() - start:7.1f} s] {msg}", file=sys.stderr, flush=True)

    results, paths = ex.run_experiments(
        args.out,
        numbers=numbers,
        quick=args.quick,
        scenario_dir=args.scenarios or ex.DEFAULT_SCENARIOS,
        seed=args.seed,
        progress=progress,
    )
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
