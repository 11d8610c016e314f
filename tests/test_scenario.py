"""Scenario files: the shipped ones load; every kind of bad input is rejected by field."""

import re
from pathlib import Path

import numpy as np
import pytest

from planner.errors import ScenarioError
from planner.scenario import build_formation, load_scenario, parse_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
SHIPPED = sorted(SCENARIOS.glob("*.toml"))

BASE = """
[mission]
name = "t"
origin = { lat_deg = 47.397742, lon_deg = 8.545594, alt_m = 488.0 }

[target]
enu_m = [0.0, 0.0, 9000.0]

[formation]
layer_axis = "up"
safe_separation_m = 1500.0
baseline_m = 1000.0
rho_hi_m = 3000.0
sigma_rad = 0.01

[[formation.layers]]
offset_m = -4000.0
count = 3

[[formation.layers]]
offset_m = -5500.0
uav_ids = [4, 5]

[[uavs]]
id = 1
enu_m = [2000.0, 0.0, 5000.0]

[[uavs]]
id = 2
enu_m = [0.0, 2000.0, 5100.0]

[[uavs]]
id = 3
enu_m = [-2000.0, 0.0, 4900.0]

[[uavs]]
id = 4
enu_m = [0.0, -2000.0, 3500.0]
sigma_rad = 0.02

[[uavs]]
id = 5
lat_deg = 47.39
lon_deg = 8.54
alt_m = 4000.0
"""


def test_base_parses():
    s = parse_scenario(BASE)
    assert s.uav_ids == (1, 2, 3, 4, 5)
    assert s.uav(4).sigma_rad == 0.02
    assert s.uav(1).sigma_rad == 0.01
    form = build_formation(s)
    assert [layer.uav_ids for layer in form.layers] == [(1, 2, 3), (4, 5)]


PAPER_VARIANTS = [p for p in SHIPPED if p.stem.startswith(("paper-", "altitude-"))]


@pytest.mark.parametrize("path", PAPER_VARIANTS, ids=lambda p: p.stem)
def test_shipped_scenarios_load(path):
    s = load_scenario(path)
    assert len(s.uavs) in (6, 9, 19)
    assert s.baseline_m == 1000.0
    assert s.safe_separation_m == 1500.0


def test_shipped_set_is_complete():
    names = {p.stem for p in SHIPPED}
    for exp in (1, 2, 3):
        assert f"paper-exp{exp}" in names
        assert f"altitude-exp{exp}" in names


def test_altitude_layers_become_offsets_from_the_target():
    text = BASE.replace("offset_m = -4000.0", "altitude_m = 5488.0")
    s = parse_scenario(text)
    # altitude 5488 m AMSL at origin 488 m: Up = 5000 m, target Up 9000 m
    assert s.layers[0].offset_m == pytest.approx(-4000.0)


def _sub(old, new, count=1):
    assert old in BASE, old
    return BASE.replace(old, new, count)


BAD = [
    (
        "unknown key",
        _sub("baseline_m = 1000.0", "baseline_m = 1000.0\nbaseline = 3"),
        "formation.baseline",
        "unknown key",
    ),
    ("unknown section", BASE + "\n[extra]\nx = 1\n", "extra", "unknown key"),
    (
        "wrong type",
        _sub("rho_hi_m = 3000.0", 'rho_hi_m = "far"'),
        "formation.rho_hi_m",
        "must be a number",
    ),
    ("wrong type int", _sub("id = 2\n", "id = 2.5\n"), r"uavs\[1\].id", "must be an integer"),
    ("missing target", re.sub(r"\[target\]\nenu_m = .*\n", "", BASE), "target", "missing"),
    ("target without position", _sub("enu_m = [0.0, 0.0, 9000.0]", ""), "target.enu_m", "required"),
    (
        "dH zero",
        _sub("safe_separation_m = 1500.0", "safe_separation_m = 0.0"),
        "formation.safe_separation_m",
        "> 0",
    ),
    (
        "dH negative",
        _sub("safe_separation_m = 1500.0", "safe_separation_m = -5.0"),
        "formation.safe_separation_m",
        "> 0",
    ),
    (
        "l equals dH",
        _sub("baseline_m = 1000.0", "baseline_m = 1500.0"),
        "formation.baseline_m",
        "smaller than the safe separation",
    ),
    (
        "l above dH",
        _sub("baseline_m = 1000.0", "baseline_m = 2000.0"),
        "formation.baseline_m",
        "smaller than the safe separation",
    ),
    ("duplicate id", _sub("id = 3\n", "id = 2\n"), r"uavs\[2\].id", "duplicate UAV id 2"),
    (
        "layer count too big",
        _sub("count = 3", "count = 4"),
        "formation.layers",
        "add up to 6 UAVs but the scenario lists 5",
    ),
    (
        "layer count too small",
        _sub("count = 3", "count = 2"),
        "formation.layers",
        "add up to 4 UAVs",
    ),
    (
        "layers too close",
        _sub("offset_m = -5500.0", "offset_m = -5000.0"),
        "formation.layers",
        "less than the safe separation",
    ),
    (
        "NaN",
        _sub("enu_m = [0.0, 2000.0, 5100.0]", "enu_m = [0.0, nan, 5100.0]"),
        r"uavs\[1\].enu_m\[1\]",
        "finite",
    ),
    ("infinite", _sub("rho_hi_m = 3000.0", "rho_hi_m = inf"), "formation.rho_hi_m", "finite"),
    ("sigma zero", _sub("sigma_rad = 0.02", "sigma_rad = 0.0"), r"uavs\[3\].sigma_rad", "> 0"),
    ("sigma negative", _sub("sigma_rad = 0.01", "sigma_rad = -0.01"), "formation.sigma_rad", "> 0"),
    (
        "layer cannot hold its UAVs",
        _sub("rho_hi_m = 3000.0", "rho_hi_m = 550.0"),
        r"formation.layers\[0\]",
        "cannot hold its 3 UAVs",
    ),
    (
        "bad model",
        _sub('layer_axis = "up"', 'layer_axis = "up"\nerror_model = "gauss"'),
        "formation.error_model",
        "must be one of",
    ),
    (
        "bad axis",
        _sub('layer_axis = "up"', 'layer_axis = "down"'),
        "formation.layer_axis",
        "must be one of",
    ),
    (
        "zero axis",
        _sub('layer_axis = "up"', "layer_axis = [0.0, 0.0, 0.0]"),
        "formation.layer_axis",
        "zero",
    ),
    (
        "layer id unknown",
        _sub("uav_ids = [4, 5]", "uav_ids = [4, 9]"),
        r"formation.layers\[1\].uav_ids",
        "UAV 9 is not in uavs",
    ),
    (
        "latitude out of range",
        _sub("lat_deg = 47.397742", "lat_deg = 97.0"),
        "mission.origin.lat_deg",
        "≤ 90",
    ),
    (
        "both position forms",
        _sub("lat_deg = 47.39\n", "lat_deg = 47.39\nenu_m = [0.0, 0.0, 0.0]\n"),
        r"uavs\[4\]",
        "either enu_m or",
    ),
    ("not toml", "[mission\nname=", "<file>", "not valid TOML"),
    (
        "vector length",
        _sub("enu_m = [0.0, 0.0, 9000.0]", "enu_m = [0.0, 9000.0]"),
        "target.enu_m",
        "3 numbers",
    ),
]


@pytest.mark.parametrize(("case", "text", "field", "reason"), BAD, ids=[b[0] for b in BAD])
def test_bad_scenario_rejected_naming_field(case, text, field, reason):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    assert re.fullmatch(field, info.value.field), (case, info.value.field)
    assert re.search(reason, info.value.reason), (case, info.value.reason)
    assert info.value.field.replace("\\", "") in str(info.value)


def test_missing_file_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "nope.toml")


def test_geodetic_uav_position_converted():
    s = parse_scenario(BASE)
    p = s.uav(5).initial_enu_m
    assert np.isfinite(p).all()
    assert p[2] == pytest.approx(4000.0 - 488.0, abs=5.0)
