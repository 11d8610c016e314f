"""What the experiments run: scenarios, σ values, objectives, methods, effort, and what the
paper reports for each experiment (§6; MODEL §7)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

SIGMAS = (0.01, 0.02, 0.05)
"""Bearing errors σ (rad) of every experiment."""
OBJECTIVES = ("paper", "crlb")
EXPERIMENTS = {1: "paper-exp1", 2: "paper-exp2", 3: "paper-exp3"}
"""Experiment number → scenario name (``DEFAULT_SCENARIOS/<name>.toml``)."""
DEFAULT_SCENARIOS = Path(__file__).resolve().parents[3] / "sitl_configs" / "scenarios"
COMPARED = ("DSSPA", "PSO", "MA")
"""The methods compared in speed and accuracy."""
METHODS = (*COMPARED, "reference", "paper formation")
"""Every row of a case: the compared methods, the centralised reference and the paper's
closed-form formation."""
ACCURACY = {"paper": 1e-6, "crlb": 1e-3}
"""Relative accuracy (to the reference cost) at which methods are compared, per objective.

The ``paper`` cost is nearly flat in the ring radii (the chord is fixed at l and the
slant ranges are dominated by the axial offset), so 1e-6 of cost is about 0.03 % of ρ_lo;
for ``crlb`` 1e-3 is ten times tighter than the 1 % that DSSPA must meet."""
LINK_LOSS = 0.3
"""Drop probability per link, direction and round of the lossy DSSPA run."""


@dataclass(frozen=True)
class Effort:
    """How hard each method tries on a case.

    Attributes:
        reference_starts: quasi-random starts of the centralised reference.
        max_rounds: DSSPA's round limit (None: the scenario's).
        iterations: PSO's and MA's iteration limit.
    """

    reference_starts: int
    max_rounds: int | None
    iterations: int


FULL = Effort(reference_starts=16, max_rounds=None, iterations=400)
QUICK = Effort(reference_starts=4, max_rounds=400, iterations=80)
"""For tests and a first look (``parallax experiments --quick``)."""


def effort(quick: bool) -> Effort:
    return QUICK if quick else FULL


# The paper's reported figures. Times are the paper's simulated seconds.
PAPER_GLOBAL_J_INV = {1: 2.72, 2: 2.68, 3: 2.25}
PAPER_SIGMA_J_INV = {1: (5.05, 3.96, 2.82), 2: (4.87, 4.12, 2.75), 3: (4.36, 3.82, 2.64)}
PAPER_CONVERGENCE_S = {
    1: {"DSSPA": 10.2, "PSO": 9.3, "MA": 7.8},
    2: {"DSSPA": 10.6, "PSO": 11.6, "MA": 11.2},
    3: {"DSSPA": 12.8, "PSO": 15.2, "MA": 14.6},
}
PAPER_FIGURES = {1: "9, 10, 11", 2: "12, 13, 14", 3: "15, 16, 17"}
