"""CPU time and memory of starting ``parallax``: this tree against an earlier commit.

    python benchmarks/cli_startup.py [--baseline REF] [--runs N]

For each command line (``--help``, ``check SCENARIO``, ``plan --help``) it runs
``python -m planner.cli ...`` with this tree and with ``REF`` (checked out in a temporary
git worktree, put first on ``PYTHONPATH``), alternating A B A B, and prints the median
user+system CPU seconds of each, the ratio this/baseline, and the largest resident set
(the children's ``ru_maxrss``). The default baseline is the last commit before the
house move (e81878e), whose command line imported every command's libraries at start.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "sitl_configs" / "scenarios" / "paper-exp3.toml"
COMMANDS = (("--help",), ("check", str(SCENARIO)), ("plan", "--help"))


def cpu_of(tree: Path, argv: tuple[str, ...]) -> tuple[float, int]:
    """(user + system CPU seconds, peak RSS in KiB) of one run of the command line."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(
        [sys.executable, "-m", "planner.cli", *argv],
        cwd=tree,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        check=True,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, after.ru_maxrss


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="e81878e", help="git ref to compare with")
    ap.add_argument("--runs", type=int, default=7, help="runs of each command and tree")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(
            ["git", "worktree", "add", "--detach", "-q", str(base), args.baseline],
            cwd=ROOT,
            check=True,
        )
        try:
            print(f"this tree vs {args.baseline}, {args.runs} runs each, alternating")
            print(f"{'command':<28} {'this [s]':>9} {'baseline [s]':>13} {'ratio':>7}")
            for argv in COMMANDS:
                this, other = [], []
                for _ in range(args.runs):
                    this.append(cpu_of(ROOT, argv)[0])
                    other.append(cpu_of(base, argv)[0])
                a, b = statistics.median(this), statistics.median(other)
                label = " ".join(Path(a).name if "/" in a else a for a in argv)
                print(f"{label:<28} {a:>9.3f} {b:>13.3f} {a / b:>7.3f}")
            peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            print(f"largest resident set of any run: {peak / 1024:.0f} MiB")
        finally:
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=False
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
