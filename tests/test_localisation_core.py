"""The localisation core: measurement model, information, fusion, CRLB, push-sum, rule."""

import math

import numpy as np
import pytest

from planner.core import gdop
from planner.core import localisation as loc
from planner.core.emitter import TrueEmitter, noisy_bearings
from planner.core.replan import ReplanRule, ReplanState, decide, predicted_gain, settled
from planner.core.sumconsensus import RunningPushSum, Total
from planner.errors import GeometryError

RING = np.array(
    [[1600 * math.cos(a), 1600 * math.sin(a), 3000.0] for a in np.linspace(0, 2 * math.pi, 12)]
)
EMITTER = np.array([300.0, -200.0, 9000.0])


def _bearings(rng, motion=loc.STATIC, n_times=3, sigma=0.01, emitter=None):
    emitter = emitter or TrueEmitter(tuple(EMITTER))
    t = np.repeat(np.arange(n_times, dtype=float) * 10.0, len(RING))
    s = np.tile(RING, (n_times, 1)) + rng.normal(0, 50, (len(t), 3))
    return noisy_bearings(emitter, t, s, sigma, sigma, rng)


@pytest.mark.parametrize("motion", [loc.STATIC, loc.MOVING])
def test_jacobian_matches_finite_differences(motion):
    rng = np.random.default_rng(1)
    b = _bearings(rng, motion)
    x = np.concatenate([EMITTER, [15.0, -5.0, 1.0]])[: loc.state_dim(motion)]
    h = loc.measurement_jacobian(b, x, motion, 4.0)
    for k in range(len(x)):
        dx = np.zeros(len(x))
        dx[k] = 1e-3
        plus = loc.residuals(b, x + dx, motion, 4.0)
        minus = loc.residuals(b, x - dx, motion, 4.0)
        np.testing.assert_allclose(-(plus - minus) / 2e-3, h[:, :, k], rtol=1e-5, atol=1e-12)


def test_snapshot_information_is_the_network_azel_information():
    ours = loc.snapshot_fisher(RING, EMITTER, 0.02, 0.02)
    theirs = gdop.fisher_information(RING, EMITTER, 0.02, "azel", np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(ours, theirs, rtol=1e-10)
    # separate sigmas: azimuth rows scale with 1/σ_az², elevation rows with 1/σ_el²
    both = loc.snapshot_fisher(RING, EMITTER, 0.01, 0.04)
    az_only = loc.snapshot_fisher(RING, EMITTER, 0.01, 1e9)
    el_only = loc.snapshot_fisher(RING, EMITTER, 1e9, 0.04)
    np.testing.assert_allclose(both, az_only + el_only, rtol=1e-9)


def test_straight_above_is_a_clear_error():
    with pytest.raises(GeometryError):
        loc.azel_jacobian(np.zeros((1, 3)), np.array([[0.0, 0.0, 100.0]]))


def test_gauss_newton_from_two_km_off_reaches_the_ml_estimate_and_is_efficient():
    """Iterated information steps from a guess 2 km off converge; over 300 noise draws
    the RMSE is the CRLB's √trace within 10 %."""
    rng = np.random.default_rng(7)
    errors = []
    info_true = None
    for _ in range(300):
        b = _bearings(rng)
        prior = loc.prior_information(EMITTER + np.array([2000.0, 0.0, 0.0]), 1e6, loc.STATIC)
        x = prior[1] @ np.linalg.inv(prior[0])
        for _ in range(12):
            yy, y = loc.information(b, x, loc.STATIC)
            x, _ = loc.fuse(prior[0] + yy, prior[1] + y)
        errors.append(x - EMITTER)
        info_true = loc.fisher(b, EMITTER, loc.STATIC)
    rmse = float(np.sqrt(np.mean(np.sum(np.array(errors) ** 2, axis=1))))
    bound = loc.crlb_sqrt_trace(info_true)
    assert 0.9 * bound < rmse < 1.1 * bound, (rmse, bound)


def test_constant_velocity_state_is_recovered():
    rng = np.random.default_rng(3)
    truth = TrueEmitter(tuple(EMITTER), (20.0, -10.0, 0.0))
    b = _bearings(rng, loc.MOVING, n_times=8, sigma=0.002, emitter=truth)
    prior = loc.prior_information(
        EMITTER + np.array([1500.0, 800.0, 0.0]), 5000.0, loc.MOVING, 50.0
    )
    x = prior[1] @ np.linalg.inv(prior[0])
    for _ in range(15):
        yy, y = loc.information(b, x, loc.MOVING, 30.0)
        x, cov = loc.fuse(prior[0] + yy, prior[1] + y)
    true_state = truth.state(30.0, loc.MOVING)
    err = x - true_state
    # within 4 σ of each component's own covariance
    assert np.all(np.abs(err) < 4 * np.sqrt(np.diag(cov))), (err, np.sqrt(np.diag(cov)))
    pos, pcov = loc.position_now(x, cov, 50.0, loc.MOVING, 30.0)
    assert np.linalg.norm(pos - truth.at(50.0)) < 4 * math.sqrt(np.trace(pcov))


def test_fuse_refuses_unobservable():
    with pytest.raises(GeometryError):
        loc.fuse(np.zeros((3, 3)), np.zeros(3))
    assert loc.crlb_sqrt_trace(np.zeros((3, 3))) == math.inf


def test_pack_round_trip():
    m = np.random.default_rng(0).normal(size=(6, 6))
    m = m + m.T
    np.testing.assert_array_equal(loc.unpack_symmetric(loc.pack_symmetric(m), 6), m)


# --- push-sum with running sums --------------------------------------------------------


def _ring(n):
    return {i: [(i - 1) % n, (i + 1) % n] for i in range(n)}


def _run_pushsum(values, nbrs, rounds, loss, rng, change=None):
    n = len(values)
    nodes = {i: RunningPushSum(2, range(n), len(nbrs[i])) for i in range(n)}
    for i, v in values.items():
        nodes[i].set_own(v)
    for r in range(rounds):
        if change is not None and r == rounds // 2:
            for i, v in change.items():
                nodes[i].set_own(v)
        totals = {i: nodes[i].emit() for i in range(n)}
        for i in range(n):
            for j in nbrs[i]:
                if rng.random() >= loss:
                    nodes[j].absorb(i, totals[i])
    return nodes


def test_pushsum_reaches_the_sum_under_30_percent_loss():
    rng = np.random.default_rng(5)
    values = {i: np.array([float(i), 1.0 + i * i]) for i in range(9)}
    want = sum(values.values())
    nodes = _run_pushsum(values, _ring(9), 400, 0.3, rng)
    for node in nodes.values():
        np.testing.assert_allclose(node.total(), want, rtol=1e-6)


def test_pushsum_tracks_a_changed_value():
    rng = np.random.default_rng(6)
    values = {i: np.array([1.0, 2.0]) for i in range(7)}
    nodes = _run_pushsum(values, _ring(7), 600, 0.2, rng, change={3: np.array([11.0, -5.0])})
    for node in nodes.values():
        np.testing.assert_allclose(node.total(), [17.0, 7.0], rtol=1e-6)


def test_pushsum_ignores_stale_foreign_and_malformed_totals():
    node = RunningPushSum(2, [0, 1], 1)
    node.set_own(np.array([1.0, 1.0]))
    good = Total(0, 2, np.array([4.0, 4.0]), 1.0)
    assert node.absorb(1, good)
    before = node.mass.copy()
    assert not node.absorb(1, Total(0, 1, np.array([2.0, 2.0]), 0.5))  # older
    assert not node.absorb(1, Total(1, 3, np.array([9.0, 9.0]), 2.0))  # other generation
    assert not node.absorb(7, Total(0, 3, np.array([9.0, 9.0]), 2.0))  # not a member
    assert not node.absorb(1, Total(0, 3, np.array([np.nan, 9.0]), 2.0))
    assert not node.absorb(1, Total(0, 3, np.array([9.0]), 2.0))
    np.testing.assert_array_equal(node.mass, before)
    assert node.ignored == 5


# --- the re-plan rule ------------------------------------------------------------------


def test_rule_threshold_hysteresis_and_interval():
    rule = ReplanRule(gain=0.2, hysteresis=0.05, min_interval_s=10.0)
    st = ReplanState()
    go, st = decide(st, 0.0, 0.19, rule)
    assert not go
    go, st = decide(st, 1.0, 0.25, rule)
    assert go and st.count == 1 and not st.armed
    go, st = decide(st, 20.0, 0.25, rule)  # not re-armed: the gain never fell below 0.15
    assert not go
    go, st = decide(st, 21.0, 0.16, rule)
    assert not go and not st.armed
    go, st = decide(st, 22.0, 0.1, rule)
    assert not go and st.armed
    go, st = decide(st, 23.0, 0.3, rule)
    assert go and st.count == 2
    _, st2 = decide(st, 24.0, 0.0, rule)
    go, _ = decide(st2, 25.0, 0.9, rule)  # armed again, but within the interval
    assert not go
    go, _ = decide(st2, 33.0, 0.9, rule)
    assert go


def test_predicted_gain_is_the_relative_gdop_drop():
    ground = np.array([0.0, 0.0, 0.0])  # an emitter on the ground below a ring 3 km up
    off = RING + np.array([2500.0, 0.0, 0.0])
    g = predicted_gain(off, RING, ground, 0.01, 0.01)
    now = loc.crlb_sqrt_trace(loc.snapshot_fisher(off, ground, 0.01, 0.01))
    new = loc.crlb_sqrt_trace(loc.snapshot_fisher(RING, ground, 0.01, 0.01))
    assert g == pytest.approx(1.0 - new / now)
    assert 0.0 < g < 1.0
    assert predicted_gain(RING, RING, ground, 0.01, 0.01) == pytest.approx(0.0)
    assert predicted_gain(RING, off, ground, 0.01, 0.01) < 0.0


def test_rule_waits_for_a_settled_significant_move():
    rule = ReplanRule(gain=0.2, hysteresis=0.05, min_interval_s=0.0, significance=3.0)
    st = ReplanState()
    assert not decide(st, 1.0, 0.9, rule, shift_m=100.0, sigma_m=40.0)[0]  # 2.5 sigma only
    assert not decide(st, 1.0, 0.9, rule, shift_m=100.0, sigma_m=10.0, settled=False)[0]
    assert decide(st, 1.0, 0.9, rule, shift_m=100.0, sigma_m=10.0, settled=True)[0]
    assert not settled(None, np.zeros(3), 5.0)
    assert settled(np.zeros(3), np.array([3.0, 0.0, 0.0]), 5.0)
    assert not settled(np.zeros(3), np.array([6.0, 0.0, 0.0]), 5.0)
