"""A node never ends an epoch without a commit unless it is cut off, and then it names
whom it was cut off from (issue 9)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from inprocess import Formation

from planner.assemble import build_epoch
from planner.runtime.node import EXIT_FAILED
from planner.runtime.node.epoch import no_commit_message
from planner.scenario import Failure, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"


def _cut_exp1():
    """UAV 3's only links are to 2 and 4; both fail at round 1."""
    sc = load_scenario(SCENARIOS / "paper-exp1.toml")
    comm = dataclasses.replace(
        sc.comm,
        edges=((1, 2), (1, 4), (1, 6), (2, 3), (3, 4), (4, 5), (5, 6)),
        failures=(Failure(2, 1), Failure(4, 1)),
    )
    return dataclasses.replace(sc, comm=comm)


def test_an_epoch_out_of_rounds_names_the_neighbours_not_heard_in_the_last_window():
    epoch = build_epoch(load_scenario(SCENARIOS / "paper-exp1.toml"))
    last, w = epoch.max_rounds - 1, epoch.schedule.window
    heard = {2: last - w - 1, 4: last - w, 6: last}  # 2 silent for w + 1 rounds, 5 never
    msg = no_commit_message((6, 5, 4, 2), heard, epoch)
    assert msg == (
        f"no committed plan after {epoch.max_rounds} rounds; "
        f"neighbours [2, 5] not heard in the last {w} rounds"
    )
    everyone = no_commit_message((2, 4), {2: last, 4: last}, epoch)
    assert everyone == f"no committed plan after {epoch.max_rounds} rounds"


def test_nodes_refuse_a_graph_that_cuts_a_uav_off_and_name_it(tmp_path):
    """The cut is known from the scenario: no node runs rounds that cannot commit."""
    form = Formation(_cut_exp1(), tmp_path, max_rounds=60)
    form.run(until=lambda f: len(f.exit_codes) == 6 and None not in f.exit_codes.values())
    for uid in form.ids:
        assert form.exit_codes[uid] == EXIT_FAILED
        st = form.status(uid)
        assert st.phase == "failed" and not st.committed
        assert "[3] cannot reach UAV 1" in st.error
