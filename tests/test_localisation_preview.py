"""The preview shows the closed loop's estimate and its 1-σ ellipse as it shrinks."""

import numpy as np
from nodeharness import SCENARIOS

from planner.apps.web.state import LiveState
from planner.apps.web.view import emitter_view
from planner.core.frames import geodetic_to_enu
from planner.scenario import load_scenario

SC = load_scenario(SCENARIOS / "localise-19.toml")


def _field(sd_e, sd_n, centre=(1600.0, 1200.0, 0.0)):
    cov = np.diag([sd_e**2, sd_n**2, 4.0])
    return {"enu_m": list(centre), "cov_m2": cov.reshape(-1).tolist(), "bearings": 40}


def test_the_ellipse_is_the_covariance_on_the_map():
    v = emitter_view(_field(30.0, 10.0), SC.origin)
    assert v is not None
    assert abs(v["semi_major_m"] - 30.0) < 1e-9 and abs(v["semi_minor_m"] - 10.0) < 1e-9
    pts = np.array(
        [geodetic_to_enu(lat, lon, 0.0 + SC.origin.alt_m, SC.origin) for lat, lon in v["points"]]
    )
    r = np.hypot((pts[:, 0] - 1600.0) / 30.0, (pts[:, 1] - 1200.0) / 10.0)
    np.testing.assert_allclose(r, 1.0, atol=1e-3)  # every point on the 1-sigma ellipse
    assert emitter_view({"enu_m": [1, 2], "cov_m2": [0] * 9}, SC.origin) is None
    assert emitter_view({"enu_m": [1, 2, 3], "cov_m2": [float("nan")] * 9}, SC.origin) is None


def test_live_state_carries_the_lowest_nodes_estimate_as_it_shrinks():
    state = LiveState(mission=SC.name, members=SC.uav_ids)
    state.origin = SC.origin
    state.update_status(5, {"phase": "verified", "emitter": _field(50.0, 40.0)})
    msg, _, _ = state.update(0, 0)
    assert msg["emitter"]["from"] == 5 and msg["emitter"]["semi_major_m"] == 50.0
    state.update_status(2, {"phase": "verified", "emitter": _field(20.0, 15.0)})
    state.update_status(5, {"phase": "verified", "emitter": _field(99.0, 99.0)})  # not lowest
    msg, _, _ = state.update(0, 0)
    assert msg["emitter"]["from"] == 2 and msg["emitter"]["semi_major_m"] == 20.0
    state.update_status(2, {"phase": "verified", "emitter": "garbage"})
    assert state.update(0, 0)[0]["emitter"]["semi_major_m"] == 20.0
