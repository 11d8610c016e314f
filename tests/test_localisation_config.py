"""The scenario's [localisation] section: parsed, defaulted, and refused with its field."""

from pathlib import Path

import pytest

from planner.core.localisation import MOVING, STATIC
from planner.errors import ScenarioError
from planner.scenario import load_scenario, parse_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sitl_configs" / "scenarios"
TEXT = (SCENARIOS / "localise-19.toml").read_text()
HEAD = TEXT.split("\n[localisation]\n")[0] + "\n"


def test_shipped_loop_scenario():
    s = load_scenario(SCENARIOS / "localise-19.toml")
    loc = s.localisation
    assert loc is not None and loc.motion == STATIC and loc.window_s is None
    assert loc.simulator is not None
    truth = loc.simulator.emitter
    # the true emitter is at least 2 km from the scenario's initial guess
    dist = sum((a - b) ** 2 for a, b in zip(truth.enu_m, s.target_enu_m, strict=True)) ** 0.5
    assert dist >= 2000.0
    assert loc.replan.gain == 0.10 and loc.replan.min_interval_s == 60.0


def test_section_is_optional_and_defaults():
    assert parse_scenario(HEAD).localisation is None
    s = parse_scenario(HEAD + '[localisation]\nmotion = "constant_velocity"\n')
    assert s.localisation.motion == MOVING and s.localisation.window_s == 60.0
    assert s.localisation.simulator is None


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ("sensor_rate_hz = 0.0", "localisation.sensor_rate_hz"),
        ("sigma_az_rad = -1.0", "localisation.sigma_az_rad"),
        ('motion = "wobbly"', "localisation.motion"),
        ("window_s = 30.0", "localisation.window_s"),
        ("replan_gain = 0.1\nreplan_hysteresis = 0.2", "localisation.replan_hysteresis"),
        ("replan_min_interval_s = -3.0", "localisation.replan_min_interval_s"),
        ("max_bearings = 2", "localisation.max_bearings"),
        ("colour = 3", "localisation.colour"),
        ("[localisation.simulator]\nspeed_h_mps = 3.0", "localisation.simulator.emitter_enu_m"),
        (
            "[localisation.simulator]\nemitter_enu_m = [1.0, 2.0]",
            "localisation.simulator.emitter_enu_m",
        ),
        (
            "[localisation.simulator]\nemitter_enu_m = [0.0, 0.0, 0.0]\n"
            "velocity_enu_mps = [5000.0, 0.0, 0.0]",
            "localisation.simulator.velocity_enu_mps",
        ),
    ],
)
def test_bad_fields_are_named(extra, field):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(HEAD + "[localisation]\n" + extra + "\n")
    assert str(err.value).startswith(field), str(err.value)
