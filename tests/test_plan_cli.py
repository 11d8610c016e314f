"""``parallax plan`` end to end, through a subprocess."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sitl_configs" / "scenarios"


def _parallax(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "planner.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
        check=False,
    )


def test_plan_paper_exp3_writes_the_plan_json(tmp_path):
    out = tmp_path / "plan.json"
    proc = _parallax("plan", str(SCENARIOS / "paper-exp3.toml"), "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "committed the same plan" in proc.stdout
    assert "round" in proc.stderr  # progress
    plan = json.loads(out.read_text(encoding="utf-8"))
    for key in (
        "objective",
        "converged",
        "rounds",
        "disagreement",
        "x",
        "gdop_m",
        "gdop_bound_m",
        "target_enu_m",
        "layer_axis",
        "error_model",
        "origin",
        "layers",
        "uavs",
    ):
        assert key in plan, key
    assert plan["objective"] == "paper" and plan["converged"] is True
    assert plan["disagreement"] < 1e-6
    assert set(plan["origin"]) == {"lat_deg", "lon_deg", "alt_m"}
    assert len(plan["uavs"]) == 19
    for u in plan["uavs"]:
        assert set(u) >= {"id", "layer", "enu_m", "lat_deg", "lon_deg", "alt_m", "sigma_rad"}
    for layer in plan["layers"]:
        q = layer["index"]
        assert plan["x"][2 * q] == pytest.approx(layer["rho_lo_m"], rel=1e-3)
    assert plan["gdop_m"] >= plan["gdop_bound_m"] > 0
    assert plan["closest_pair_m"] >= plan["min_separation_m"]


def test_plan_crlb_with_loss_sigma_and_reference(tmp_path):
    out = tmp_path / "plan.json"
    proc = _parallax(
        "plan",
        str(SCENARIOS / "paper-exp2.toml"),
        "--objective",
        "crlb",
        "--link-loss",
        "0.3",
        "--sigma",
        "0.02",
        "--seed",
        "4",
        "--reference",
        "--quiet",
        "--json",
        str(out),
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    plan = json.loads(out.read_text(encoding="utf-8"))
    assert plan["objective"] == "crlb" and plan["link_loss"] == 0.3 and plan["seed"] == 4
    assert {u["sigma_rad"] for u in plan["uavs"]} == {0.02}
    assert plan["gdop_m"] <= 1.01 * plan["reference"]["gdop_m"]
    assert "centralised reference" in proc.stdout


def test_plan_reports_bad_input_clearly(tmp_path):
    proc = _parallax("plan", str(SCENARIOS / "paper-exp1.toml"), "--link-loss", "1.5")
    assert proc.returncode == 2
    assert "--link-loss" in proc.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text(
        (SCENARIOS / "paper-exp1.toml")
        .read_text(encoding="utf-8")
        .replace(
            "edges = [[1, 2], [1, 4], [1, 6], [2, 3], [3, 4], [4, 5], [5, 6]]",
            "edges = [[1, 2], [2, 3], [4, 5], [5, 6]]",
        ),
        encoding="utf-8",
    )
    proc = _parallax("plan", str(bad))
    assert proc.returncode == 2
    assert "not connected" in proc.stderr
