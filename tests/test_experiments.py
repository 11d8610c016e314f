"""``parallax experiments --quick`` on experiment 1: figures, report sections, sane numbers."""

from __future__ import annotations

import re

import matplotlib
import pytest

matplotlib.use("Agg")

from planner.apps import experiments as ex
from planner.cli import main


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiments")
    assert main(["experiments", "--quick", "--experiment", "1", "--out", str(out)]) == 0
    return out


def test_writes_the_four_figures_small_and_valid(quick_run):
    figs = sorted((quick_run / "figures").glob("*.png"))
    assert [f.name for f in figs] == [
        "exp1_global.png",
        "exp1_local.png",
        "exp1_methods.png",
        "exp1_sigma.png",
    ]
    for f in figs:
        data = f.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert 5_000 < len(data) <= 120_000


def test_report_has_the_sections_tables_and_figure_links(quick_run):
    text = (quick_run / "experiments.md").read_text(encoding="utf-8")
    assert text.startswith("# The paper's experiments, reproduced")
    assert "## The paper's formation against the physical bound" in text
    assert "## Experiment 1: 6 UAVs, layers [6]" in text
    assert "## Experiment 2" not in text
    for link in re.findall(r"\]\((figures/[^)]+)\)", text):
        assert (quick_run / link).is_file()
    # one row per method, objective and σ
    for obj in ("paper", "crlb"):
        for sigma in ("0.01", "0.02", "0.05"):
            for method in ("DSSPA", "PSO", "MA", "reference", "paper formation"):
                assert f"| {obj} | {sigma} | {method} |" in text
    assert "| 2.72 |" in text  # the paper's figure beside ours
    assert "## The paper's claims" in text
    assert "30 % independent, asymmetric link loss" in text


def test_quick_numbers_reproduce_the_claims_we_make():
    res = ex.run_experiment(1, sigmas=(0.01, 0.05), quick=True)
    for (obj, sigma), case in res.cases.items():
        d, ref = case.runs["DSSPA"], case.runs["reference"]
        assert case.committed_identical, (obj, sigma)
        assert d.gdop_m <= ref.gdop_m * 1.01
        for name in ("PSO", "MA"):
            assert case.runs[name].cost <= ref.cost * (1.0 + ex.ACCURACY[obj])
        assert d.gdop_m >= d.bound_m
        if obj == "crlb":  # and under 30 % asymmetric link loss
            assert case.lossy is not None
            assert case.lossy.status == "every surviving node committed the same plan"
            assert case.lossy.gdop_m <= ref.gdop_m * 1.01
    # J⁻¹ falls as σ grows (both objectives scale with σ: exactly 1/σ here)
    for obj in ("paper", "crlb"):
        lo, hi = res.cases[(obj, 0.01)].runs["DSSPA"], res.cases[(obj, 0.05)].runs["DSSPA"]
        assert hi.cost / lo.cost == pytest.approx(5.0, rel=1e-6)
    # the paper's formation is worse in network GDOP than the crlb plan
    crlb = res.cases[("crlb", 0.01)]
    assert crlb.runs["reference"].gdop_m < crlb.runs["paper formation"].gdop_m
