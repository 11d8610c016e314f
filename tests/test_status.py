"""One status convention for the solvers' and the simulation's results."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner.core.baselines.common import MESSAGES, SwarmStatus
from planner.core.baselines.pso import Box, minimize_pso
from planner.core.baselines.reference import ReferenceStatus
from planner.core.status import Status
from planner.runtime.simulate import SimulationStatus

TABLES = [SwarmStatus, ReferenceStatus, SimulationStatus]


@pytest.mark.parametrize("table", TABLES, ids=lambda t: t.__name__)
def test_codes_are_distinct_integers_with_words(table):
    assert issubclass(table, Status)
    codes = [int(s) for s in table]
    assert codes == list(range(len(codes)))
    for s in table:
        assert s == int(s) and table(int(s)) is s
        assert json.loads(json.dumps({"status": s})) == {"status": int(s)}
        assert s.message and isinstance(s.success, bool)
    assert sum(s.success for s in table) >= 1
    assert not all(s.success for s in table)


def test_swarm_success_follows_the_status():
    assert [s.name for s in SwarmStatus if s.success] == ["CONVERGED", "TARGET_REACHED"]
    assert MESSAGES[SwarmStatus.MAX_EVALUATIONS] == "evaluation budget spent"
    box = Box.of([-1.0, -1.0], [1.0, 1.0])
    stopped = minimize_pso(lambda x: float(np.sum(x**2)), box, max_iterations=2, patience=50)
    assert stopped.status == SwarmStatus.MAX_ITERATIONS
    assert stopped.message == SwarmStatus.MAX_ITERATIONS.message
    assert not stopped.success
    reached = minimize_pso(lambda x: float(np.sum(x**2)), box, target_cost=1.0)
    assert reached.status == SwarmStatus.TARGET_REACHED and reached.success
