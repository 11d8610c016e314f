"""``parallax check``: the paper's experiment 3 and the JSON report, run as a user runs it."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from planner.commands.check import check_report
from planner.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sitl_configs" / "scenarios"


def _run(*args):
    return subprocess.run(
        [sys.executable, "-m", "planner.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        check=False,
    )


def test_experiment_3_radii_and_json(tmp_path):
    out = tmp_path / "check.json"
    proc = _run("check", str(SCENARIOS / "paper-exp3.toml"), "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    for key in (
        "target_enu_m",
        "layer_axis",
        "layers",
        "paper_optimum",
        "gdop_bound_m",
        "error_model",
    ):
        assert key in report
    radii = [layer["rho_lo_m"] for layer in report["layers"]]
    assert radii == pytest.approx([577.35, 1000.00, 1618.03], abs=0.01)
    x = report["paper_optimum"]["x"]
    assert x[0::2] == pytest.approx([577.35, 1000.00, 1618.03], abs=0.01)
    for layer in report["layers"]:
        assert set(layer) >= {"offset_m", "uav_ids", "rho_lo_m", "rho_hi_m"}
    uavs = report["paper_optimum"]["uavs"]
    assert [u["id"] for u in uavs] == list(range(1, 20))
    for u in uavs:
        assert set(u) >= {"id", "layer", "enu_m", "lat_deg", "lon_deg", "alt_m", "sigma_rad"}
    target = np.array(report["target_enu_m"])
    for layer in report["layers"]:
        ring = [np.array(u["enu_m"]) for u in uavs if u["layer"] == layer["index"]]
        # every UAV of the layer on the ring at ρ_lo, in the layer plane (East = const)
        for p in ring:
            assert np.hypot(*(p - target)[1:]) == pytest.approx(layer["rho_lo_m"], rel=1e-9)
            assert p[0] - target[0] == pytest.approx(layer["offset_m"], abs=1e-6)
        # closed regular polygon: each UAV has exactly two others at l (1 for n = 2)
        n = len(ring)
        d = np.linalg.norm(np.array(ring)[:, None] - np.array(ring)[None], axis=2)
        at_l = np.isclose(d, 1000.0, rtol=1e-9).sum(axis=1)
        assert list(at_l) == [2] * n
        assert d[~np.eye(n, dtype=bool)].min() == pytest.approx(1000.0, rel=1e-9)
    opt = report["paper_optimum"]
    assert report["gdop_bound_m"] < opt["gdop_m"]
    assert "577.35" in proc.stdout and "1618.03" in proc.stdout


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_checks(path):
    report = check_report(load_scenario(path))
    uavs = report["paper_optimum"]["uavs"]
    pos = np.array([u["enu_m"] for u in uavs])
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(pos)) * 1e9
    assert d.min() >= report["min_separation_m"]
    assert np.isfinite(report["paper_optimum"]["gdop_m"])


def test_bad_scenario_exits_nonzero_naming_the_field(tmp_path):
    text = (
        (SCENARIOS / "paper-exp1.toml")
        .read_text()
        .replace("baseline_m = 1000.0", "baseline_m = 1600.0")
    )
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    proc = _run("check", str(bad))
    assert proc.returncode == 2
    assert "formation.baseline_m" in proc.stderr
    assert "Traceback" not in proc.stderr
