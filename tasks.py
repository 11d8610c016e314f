#!/usr/bin/env python3
"""Set-up-and-run entry points for a fresh machine with only Python ≥ 3.11 and pip.

    python3 tasks.py demo    # create .venv, install the project, run the local formation demo
                             # (19 planner nodes and 19 mock vehicles on loopback)
    python3 tasks.py test    # create .venv, install the project, run ruff and the whole test suite

Extra arguments after ``test`` go to pytest (e.g. ``python3 tasks.py test -k gdop``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
DEMO_SCENARIO = ROOT / "sitl_configs" / "scenarios" / "altitude-exp3.toml"
DEMO_OUT = ROOT / "out"


def run(*cmd: str | os.PathLike[str]) -> None:
    print("+", " ".join(str(c) for c in cmd), flush=True)
    subprocess.run([str(c) for c in cmd], cwd=ROOT, check=True)


def setup() -> None:
    if sys.version_info < (3, 11):  # noqa: UP036 - tasks.py may be run by an older python3
        sys.exit(f"parallax needs Python 3.11 or newer, this is {sys.version.split()[0]}")
    if not (BIN / "python").exists():
        print(f"creating {VENV}", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    run(
        BIN / "python",
        "-m",
        "pip",
        "install",
        "--quiet",
        "--disable-pip-version-check",
        "-e",
        f"{ROOT}[dev]",
    )


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("demo", "test"):
        print(__doc__)
        return 2
    setup()
    try:
        if argv[0] == "demo":
            # 19 planner nodes and 19 mock vehicles on loopback; exits 0 only when every
            # vehicle's mission was read back and matched
            DEMO_OUT.mkdir(exist_ok=True)
            run(BIN / "parallax", "swarm", DEMO_SCENARIO, "--json", DEMO_OUT / "demo.json",
                *argv[1:])
        else:
            lint = [
                p
                for p in ("planner", "links", "tests", "benchmarks", "tasks.py")
                if (ROOT / p).exists()
            ]
            run(BIN / "ruff", "check", *lint)
            # pytest exits 5 when it collected no test: that is a failure here too
            run(BIN / "python", "-m", "pytest", *argv[1:])
    except subprocess.CalledProcessError as exc:
        return exc.returncode or 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
