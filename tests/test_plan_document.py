"""The typed plan document: one writer, one reader, round trips for every producer."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from planner.commands.check import check_report
from planner.commands.plan import plan_report
from planner.errors import ScenarioError
from planner.plan.document import Commit, digest_of, store_plan
from planner.plan.read import load_plan, parse_plan
from planner.runtime.simulate import run_scenario
from planner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"


@pytest.fixture(scope="module")
def planned():
    scenario = load_scenario(SCENARIOS / "altitude-exp2.toml")
    run = run_scenario(scenario, record=False)
    return scenario, plan_report(scenario, run, link_loss=0.0, seed=0, wall_s=1.25)


def test_plan_output_reads_back_to_the_same_document(planned):
    _, plan = planned
    doc = json.loads(json.dumps(plan.to_json()))
    again = parse_plan(doc)
    assert again == plan
    assert json.dumps(again.to_json()) == json.dumps(doc)  # same fields, same order
    assert list(doc)[:3] == ["scenario", "objective", "form"]
    assert doc["uavs"] == sorted(doc["uavs"], key=lambda u: u["id"])


def test_a_nodes_committed_copy_round_trips_and_stores_atomically(planned, tmp_path):
    import dataclasses

    _, plan = planned
    assert plan.x is not None
    commit = Commit(members=plan.uav_ids, epoch=0, committed_by=3, plan_digest=digest_of(plan.x))
    node_copy = dataclasses.replace(plan, mission=None, run=None, commit=commit)
    path = store_plan(tmp_path, "altitude-exp2", 3, node_copy)
    assert path.name == "altitude-exp2-uav3-plan.json"
    assert not list(tmp_path.glob("*.tmp"))
    back = load_plan(path)
    assert back == node_copy and back.commit == commit
    assert list(back.to_json())[-4:] == ["members", "epoch", "committed_by", "plan_digest"]


def test_the_check_report_is_a_plan_of_the_paper_optimum(planned):
    scenario, _ = planned
    report = json.loads(json.dumps(check_report(scenario)))
    plan = parse_plan(report)
    assert plan.objective == "paper" and plan.mission == scenario.name
    assert plan.x == tuple(report["paper_optimum"]["x"])
    assert plan.gdop_m == report["paper_optimum"]["gdop_m"]
    assert [u.id for u in plan.uavs] == sorted(scenario.uav_ids)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.update(x=d["x"][:-1]), "x"),
        (lambda d: d.update(objective="best"), "objective"),
        (lambda d: d.update(colour="red"), "colour"),
        (lambda d: d["layers"][1].update(index=5), "layers[1].index"),
        (lambda d: d["uavs"][0].update(layer=1 - d["uavs"][0]["layer"]), "uavs[0].layer"),
        (lambda d: d["layers"][0]["uav_ids"].append(99), "layers"),
        (lambda d: d.update(gdop_m=-1.0), "gdop_m"),
        (lambda d: d.update(rounds="many"), "rounds"),
        (lambda d: d.update(converged=False), "converged"),
        (lambda d: d.pop("origin"), "origin"),
        (lambda d: d.update(epoch=2), "members"),  # a commit without its other fields
    ],
)
def test_bad_fields_are_named(planned, mutate, field):
    _, plan = planned
    doc = copy.deepcopy(plan.to_json())
    mutate(doc)
    with pytest.raises(ScenarioError) as info:
        parse_plan(doc)
    assert info.value.field == field, info.value


def test_uncommitted_plans_are_read_only_when_asked(planned):
    _, plan = planned
    doc = {**plan.to_json(), "converged": False}
    assert parse_plan(doc, allow_uncommitted=True).converged is False


def test_a_fifo_or_binary_file_is_one_clear_error(tmp_path):
    import os

    fifo = tmp_path / "plan.fifo"
    os.mkfifo(fifo)
    with pytest.raises(ScenarioError, match="not a regular file"):
        load_plan(fifo)  # would block forever if it were opened
    binary = tmp_path / "plan.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_plan(binary)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ScenarioError, match=r"nested too deeply|expected a JSON object"):
        load_plan(deep)
