"""The paper's three experiments (§6): DSSPA, PSO, MA and the centralised reference.

:func:`run_experiments` runs every case (:mod:`.cases`, :mod:`.runs`), draws the figures
(:mod:`.figures`) and writes the Markdown report (:mod:`.report`, :mod:`.claims`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

from planner.apps.experiments.cases import (
    ACCURACY,
    DEFAULT_SCENARIOS,
    EXPERIMENTS,
    LINK_LOSS,
    OBJECTIVES,
    SIGMAS,
)
from planner.apps.experiments.claims import claims
from planner.apps.experiments.figures import plot_experiment
from planner.apps.experiments.report import experiment_section, introduction, physical_bound
from planner.apps.experiments.runs import (
    Case,
    ExperimentResult,
    MethodRun,
    run_case,
    run_experiment,
)

__all__ = [
    "ACCURACY",
    "DEFAULT_SCENARIOS",
    "EXPERIMENTS",
    "LINK_LOSS",
    "OBJECTIVES",
    "SIGMAS",
    "Case",
    "ExperimentResult",
    "MethodRun",
    "plot_experiment",
    "render_report",
    "run_case",
    "run_experiment",
    "run_experiments",
]


def render_report(
    results: Sequence[ExperimentResult], *, figure_prefix: str = "figures/", quick: bool = False
) -> str:
    """The whole markdown report."""
    lines = introduction(quick) + physical_bound(results) + claims(results)
    for res in results:
        lines += experiment_section(res, figure_prefix)
    return "\n".join(lines).rstrip() + "\n"


def run_experiments(
    out_dir: Path,
    *,
    numbers: Sequence[int] = (1, 2, 3),
    quick: bool = False,
    scenario_dir: Path = DEFAULT_SCENARIOS,
    seed: int = 0,
    report_name: str = "experiments.md",
    extra_text: str = "",
    progress: Callable[[str], None] | None = None,
) -> tuple[list[ExperimentResult], list[Path]]:
    """Run the experiments; write ``out_dir/figures/*.png`` and ``out_dir/report_name``."""
    out_dir = Path(out_dir)
    fig_dir = out_dir / "figures"
    results: list[ExperimentResult] = []
    paths: list[Path] = []
    for n in numbers:
        res = run_experiment(
            n, scenario_dir=scenario_dir, quick=quick, seed=seed, progress=progress
        )
        results.append(res)
        paths += plot_experiment(res, fig_dir)
    report = render_report(results, figure_prefix="figures/", quick=quick)
    if extra_text:
        report += "\n" + extra_text.rstrip() + "\n"
    out_dir.mkdir(parents=True, exist_ok=True)
    report_path = out_dir / report_name
    tmp = report_path.with_suffix(".tmp")
    tmp.write_text(report, encoding="utf-8")
    os.replace(tmp, report_path)
    paths.append(report_path)
    return results, paths
