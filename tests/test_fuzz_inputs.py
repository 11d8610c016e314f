"""Every command that reads a plan or a scenario refuses a corrupted one with one clear
line and exit status 2: the generated corpora of tests/fuzzcorpus.py (80 plan files,
a scenario corpus from every shipped scenario, a FIFO), never a traceback."""

from __future__ import annotations

import json
import logging
import random
import subprocess
import sys
from pathlib import Path

import pytest
from fuzzcorpus import (
    PLAN_CORPUS_SIZE,
    make_fifo,
    plan_mutations,
    scenario_mutations,
    write_corpus,
)

from planner.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sitl_configs" / "scenarios"
SCENARIO_MUTATIONS = 24  # per shipped scenario


def _one_line_refusal(capsys: pytest.CaptureFixture[str], code: int, command: str) -> str:
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, (command, code, out[-500:], err[-500:])
    assert len(lines) == 1 and lines[0].startswith(f"parallax {command}: error: "), err
    return lines[0]


@pytest.fixture(scope="module")
def good_plan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan") / "plan.json"
    assert main(["plan", str(SCENARIOS / "paper-exp1.toml"), "--quiet", "--json", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def plan_corpus(good_plan: Path, tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    doc = json.loads(good_plan.read_text(encoding="utf-8"))
    folder = tmp_path_factory.mktemp("plan-corpus")
    paths = write_corpus(folder, plan_mutations(doc, random.Random(12)), ".json")
    assert len(paths) == PLAN_CORPUS_SIZE
    return [*paths, make_fifo(folder, "fifo.json"), folder]


@pytest.fixture(scope="module")
def scenario_corpus(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp("scenario-corpus")
    items = []
    for k, path in enumerate(sorted(SCENARIOS.glob("*.toml"))):
        text = path.read_text(encoding="utf-8")
        items += scenario_mutations(path.stem, text, random.Random(k), SCENARIO_MUTATIONS)
    return [*write_corpus(folder, items, ".toml"), make_fifo(folder, "fifo.toml")]


def test_the_good_plan_is_read_by_every_command(good_plan, capsys):
    assert main(["preview", "--plan", str(good_plan)]) == 0
    scenario = str(SCENARIOS / "paper-exp1.toml")
    assert main(["preview", "--scenario", scenario, "--plan", str(good_plan)]) == 0
    capsys.readouterr()


def test_every_corrupted_plan_gets_one_line_and_exit_2(plan_corpus, capsys):
    scenario = str(SCENARIOS / "paper-exp1.toml")
    reasons = set()
    for path in plan_corpus:
        for argv, command in (
            (["preview", "--plan", str(path)], "preview"),
            (["preview", "--scenario", scenario, "--plan", str(path)], "preview"),
            (
                ["upload", "--vehicle", "udpout:127.0.0.1:9", "--plan", str(path), "--id", "1"],
                "upload",
            ),
        ):
            reasons.add(_one_line_refusal(capsys, main(argv), command).split(": ", 2)[-1][:30])
    assert len(reasons) > 20  # the corpus is varied, and so are the reasons given


@pytest.fixture(autouse=True)
def _keep_logging():
    """parallax node sets up logging on the (captured) stderr: undo it after each test."""
    handlers = list(logging.root.handlers)
    yield
    logging.root.handlers[:] = handlers


def test_every_corrupted_scenario_gets_one_line_and_exit_2(
    scenario_corpus, good_plan, capsys, tmp_path
):
    assert len(scenario_corpus) > 6 * SCENARIO_MUTATIONS * 0.9
    for path in scenario_corpus:
        runs = [
            (["check", str(path)], "check"),
            (["plan", str(path), "--quiet"], "plan"),
            (["swarm", str(path), "--workdir", str(tmp_path / "swarm")], "swarm"),
            (["node", "--scenario", str(path), "--id", "1", "--state-dir", str(tmp_path)], "node"),
            (["preview", "--scenario", str(path), "--plan", str(good_plan)], "preview"),
        ]
        for argv, command in runs:
            _one_line_refusal(capsys, main(argv), command)


def test_experiments_refuse_a_corrupted_scenario(scenario_corpus, capsys, tmp_path):
    scenarios = tmp_path / "scenarios"
    scenarios.mkdir()
    for path in [p for p in scenario_corpus if "exp1" in p.name and p.suffix == ".toml"][:6]:
        (scenarios / "paper-exp1.toml").write_bytes(path.read_bytes())
        argv = [
            "experiments",
            "--experiment",
            "1",
            "--scenarios",
            str(scenarios),
            "--out",
            str(tmp_path / "o"),
        ]
        _one_line_refusal(capsys, main(argv), "experiments")
    assert not (tmp_path / "o").exists()  # nothing was written


def test_a_plan_of_another_scenario_is_refused(good_plan, capsys):
    for scenario, expected in (
        ("paper-exp3.toml", "the plan is of mission 'paper-exp1' but the scenario is 'paper-exp3'"),
        ("altitude-exp1.toml", "mission 'paper-exp1'"),
    ):
        code = main(["preview", "--scenario", str(SCENARIOS / scenario), "--plan", str(good_plan)])
        assert expected in _one_line_refusal(capsys, code, "preview")


def test_a_19_uav_plan_with_a_6_uav_scenario_names_the_difference(tmp_path, capsys):
    big = tmp_path / "exp3.json"
    assert main(["check", str(SCENARIOS / "altitude-exp3.toml"), "--json", str(big)]) == 0
    doc = json.loads(big.read_text(encoding="utf-8"))
    doc["scenario"] = "altitude-exp1"  # same name: the UAVs and layers must still agree
    big.write_text(json.dumps(doc), encoding="utf-8")
    capsys.readouterr()
    code = main(
        [
            "preview",
            "--scenario",
            str(SCENARIOS / "altitude-exp1.toml"),
            "--plan",
            str(big),
            "--out",
            str(tmp_path / "o"),
        ]
    )
    line = _one_line_refusal(capsys, code, "preview")
    assert "19 UAVs do not match the scenario's 6" in line and "not in the scenario" in line
    assert not (tmp_path / "o").exists()  # refused before anything was written


@pytest.mark.parametrize("name", ["binary", "deep-nesting", "fifo"])
def test_a_real_process_prints_one_line_and_no_traceback(plan_corpus, scenario_corpus, name):
    plan = next(p for p in plan_corpus if name in p.name)
    scen = next(p for p in scenario_corpus if name in p.name)
    for argv in (["preview", "--plan", str(plan)], ["check", str(scen)]):
        proc = subprocess.run(
            [sys.executable, "-m", "planner.cli", *argv],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
            check=False,
        )
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
