"""The layered formation model: neighbours, rings, bounds, projection, assignment."""

import itertools
import math

import numpy as np
import pytest

from planner.core import formation as fm
from planner.core import units
from planner.core.frames import layer_basis
from planner.errors import GeometryError

TARGET = np.array([10_000.0, 10_000.0, 10_000.0])


@pytest.mark.parametrize("axis", ["up", "east", (0.3, 0.4, 1.0)])
def test_optimal_neighbours_distance_l_equal_range_same_layer(axis):
    basis = layer_basis(axis)
    rng = np.random.default_rng(21)
    l_m = 1000.0
    for _ in range(100):
        s = TARGET + rng.uniform(-3e4, 3e4, 3)
        rho = np.linalg.norm((basis.T @ (TARGET - s))[:2])
        if rho < l_m:
            continue
        pair = units.optimal_neighbours(s, TARGET, l_m, basis)
        r_i = np.linalg.norm(s - TARGET)
        for s_j in pair:
            assert np.linalg.norm(s_j - s) == pytest.approx(l_m, rel=1e-9)
            assert np.linalg.norm(s_j - TARGET) == pytest.approx(r_i, rel=1e-9)
            # same layer: equal axial coordinate
            assert (s_j - s) @ basis[:, 2] == pytest.approx(0.0, abs=1e-9 * r_i)
        assert np.linalg.norm(pair[0] - pair[1]) > 1.0  # two distinct solutions


def test_optimal_neighbour_lies_on_the_same_ring():
    basis = layer_basis("up")
    s = TARGET + np.array([1500.0, 0.0, -4000.0])
    for s_j in units.optimal_neighbours(s, TARGET, 1000.0, basis):
        assert np.hypot(*(s_j - TARGET)[:2]) == pytest.approx(1500.0, rel=1e-12)


def test_no_optimal_neighbour_when_l_exceeds_twice_rho():
    s = TARGET + np.array([400.0, 0.0, -3000.0])
    with pytest.raises(GeometryError, match="no optimal neighbour"):
        units.optimal_neighbours(s, TARGET, 1000.0, layer_basis("up"))


@pytest.mark.parametrize(
    ("n", "rho"), [(3, 577.3502691896258), (6, 1000.0), (10, 1618.033988749895)]
)
def test_nonoverlap_bound_is_closed_regular_polygon(n, rho):
    assert fm.nonoverlap_bound(n, 1000.0) == pytest.approx(rho, rel=1e-12)
    step = fm.ring_step(rho, 1000.0)
    assert n * step == pytest.approx(2 * math.pi, rel=1e-12)


def _formation(sizes, axis="east", offsets=None, rho_hi=3000.0):
    offsets = offsets or [25_000.0 + 1500.0 * q for q in range(len(sizes))]
    layers, start = [], 1
    for q, n in enumerate(sizes):
        ids = tuple(range(start, start + n))
        start += n
        layers.append(fm.Layer(q, offsets[q], ids, fm.nonoverlap_bound(n, 1000.0), rho_hi))
    return fm.Formation(TARGET, layer_basis(axis), 1000.0, tuple(layers))


def test_slots_chain_adjacent_pairs_exactly_l_apart_on_the_layer():
    form = _formation([3, 6, 10])
    rng = np.random.default_rng(22)
    cs = form.constraint_set()
    for _ in range(20):
        x = cs.project(np.column_stack([rng.uniform(0, 4000, 3), rng.uniform(-7, 7, 3)]).ravel())
        p = fm.slot_positions(x, form)
        for i, j in fm.unit_pairs(form):
            assert np.linalg.norm(p[i] - p[j]) == pytest.approx(1000.0, rel=1e-12)
        h = fm.axial_offsets(p, TARGET, form.basis)
        np.testing.assert_allclose(h, np.repeat([25000.0, 26500.0, 28000.0], [3, 6, 10]))
        # nobody closer than l: the ring never overlaps itself within ρ ≥ ρ_lo
        assert fm.min_separation(p)[0] >= 1000.0 * (1 - 1e-9)


def test_projection_idempotent_and_keeps_feasible_points():
    form = _formation([3, 6])
    cs = form.constraint_set()
    rng = np.random.default_rng(23)
    for _ in range(500):
        x = rng.uniform(-1e4, 1e4, form.dim)
        x[1::2] = rng.uniform(-50, 50, 2)
        p = cs.project(x)
        assert cs.contains(p)
        np.testing.assert_array_equal(cs.project(p), p)
    for _ in range(500):
        feasible = np.column_stack(
            [rng.uniform(cs.rho_lo, cs.rho_hi), rng.uniform(-math.pi, math.pi, 2)]
        ).ravel()
        np.testing.assert_array_equal(cs.project(feasible), feasible)


def test_projection_is_the_nearest_point_of_the_box():
    cs = fm.ConstraintSet(np.array([500.0]), np.array([3000.0]))
    rng = np.random.default_rng(24)
    for _ in range(200):
        x = np.array([rng.uniform(-1e4, 1e4), rng.uniform(-3, 3)])
        p = cs.project(x)
        candidates = np.column_stack([rng.uniform(500, 3000, 1000), np.full(1000, x[1])])
        assert abs(p[0] - x[0]) <= np.min(np.abs(candidates[:, 0] - x[0])) + 1e-12
        assert p[1] == x[1]


def test_wrap_angle_range():
    a = np.array([-10.0, -math.pi, 0.0, math.pi, 3 * math.pi + 0.1, 1e3])
    w = fm.wrap_angle(a)
    assert np.all(np.abs(w) <= math.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)


def test_slot_assignment_is_exact_minimum_transit():
    rng = np.random.default_rng(25)
    for _ in range(30):
        slots = rng.uniform(-1e3, 1e3, (6, 3))
        current = rng.uniform(-1e3, 1e3, (6, 3))
        perm, total = fm.assign_slots(slots, current)
        assert sorted(perm) == list(range(6))
        best = min(
            sum(np.linalg.norm(current[i] - slots[p[i]]) for i in range(6))
            for p in itertools.permutations(range(6))
        )
        assert total == pytest.approx(best, rel=1e-12)


def test_layer_assignment_minimises_climb_under_capacities():
    basis = layer_basis("up")
    t = np.zeros(3)
    pos = np.array([[0, 0, -100.0], [0, 0, -1400.0], [0, 0, -1600.0], [0, 0, -50.0]])
    got = fm.assign_layers(pos, t, basis, np.array([0.0, -1500.0]), [2, 2])
    assert list(got) == [0, 1, 1, 0]
    got = fm.assign_layers(pos, t, basis, np.array([0.0, -1500.0]), [2, 2], fixed={0: 1})
    assert list(got) == [1, 0, 1, 0]
    with pytest.raises(GeometryError, match="hold 3 UAVs"):
        fm.assign_layers(pos, t, basis, np.array([0.0, -1500.0]), [2, 1])


def test_layers_closer_than_safe_separation_rejected():
    fm.check_layer_offsets(np.array([0.0, 1500.0, 3000.0]), 1500.0)
    with pytest.raises(GeometryError, match="safe separation"):
        fm.check_layer_offsets(np.array([0.0, 3000.0, 1499.0]), 1500.0)


def test_separation_check_names_the_pair():
    p = np.array([[0.0, 0, 0], [500.0, 0, 0], [510.0, 0, 0]])
    with pytest.raises(GeometryError, match="UAVs 8 and 9"):
        fm.check_separation(p, (7, 8, 9), 100.0)
    fm.check_separation(p, (7, 8, 9), 5.0)


def test_paper_optimum_rings_at_lower_bound_and_minimum_transit_rotation():
    form = _formation([3, 6])
    rng = np.random.default_rng(26)
    current = {
        i: TARGET
        + np.array([25_000.0 + 1500.0 * (i > 3), 0, 0])
        + np.r_[0, rng.normal(size=2) * 2000]
        for i in range(1, 10)
    }
    x = fm.paper_optimum(form, current)
    np.testing.assert_allclose(x[0::2], [fm.nonoverlap_bound(3, 1e3), fm.nonoverlap_bound(6, 1e3)])
    # no other rotation of layer 0 gives a shorter minimum-transit assignment
    cur0 = np.array([current[i] for i in (1, 2, 3)])
    best = fm.assign_slots(fm.layer_slots(form, 0, x[0], x[1]), cur0)[1]
    for phi in np.linspace(-math.pi, math.pi, 2000):
        assert fm.assign_slots(fm.layer_slots(form, 0, x[0], phi), cur0)[1] >= best - 1e-6
