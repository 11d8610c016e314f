"""Frames: layer basis, LOS and observation-plane rotations, geodetic conversion."""

import itertools

import numpy as np
import pymap3d
import pytest

from planner.core import frames
from planner.errors import GeometryError

AXES = ["up", "east", "north", (0.3, -0.2, 0.9), (1.0, 1.0, 0.0)]


@pytest.mark.parametrize("axis", AXES)
def test_layer_basis_is_right_handed_orthonormal(axis):
    b = frames.layer_basis(axis)
    np.testing.assert_allclose(b.T @ b, np.eye(3), atol=1e-15)
    assert np.linalg.det(b) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(b[:, 2], frames.axis_vector(axis), atol=1e-15)


def test_named_axes_match_conventions():
    np.testing.assert_array_equal(frames.layer_basis("up"), np.eye(3))
    # paper's frame: layers stacked along East; in-plane axes North then Up
    np.testing.assert_array_equal(
        frames.layer_basis("east"), np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], float)
    )


def test_bad_axis_rejected():
    with pytest.raises(GeometryError):
        frames.axis_vector((0.0, 0.0, 0.0))
    with pytest.raises(GeometryError):
        frames.axis_vector("sideways")


@pytest.mark.parametrize("axis", AXES)
def test_obs_and_los_frames_orthonormal_and_consistent(axis):
    rng = np.random.default_rng(4)
    basis = frames.layer_basis(axis)
    for _ in range(50):
        s = rng.uniform(-5e4, 5e4, 3)
        t = rng.uniform(-5e4, 5e4, 3)
        obs = frames.obs_frame(s, t, basis)
        los = frames.los_frame(s, t, basis)
        for c in (obs, los):
            np.testing.assert_allclose(c.T @ c, np.eye(3), atol=1e-13)
            assert np.linalg.det(c) == pytest.approx(1.0, abs=1e-13)
        u = (t - s) / np.linalg.norm(t - s)
        np.testing.assert_allclose(los[:, 0], u, atol=1e-13)  # X1 along the line of sight
        np.testing.assert_allclose(obs[:, 2], basis[:, 2], atol=1e-15)  # Z2 = n
        # X2 is the projection of S→T on the layer plane
        proj = u - (u @ basis[:, 2]) * basis[:, 2]
        np.testing.assert_allclose(obs[:, 0], proj / np.linalg.norm(proj), atol=1e-12)
        np.testing.assert_allclose(obs[:, 1], los[:, 1], atol=1e-13)  # Y1 = Y2
        # the LOS frame is the observation frame turned by the sight elevation
        _, el = frames.sight_angles(s, t, basis)
        np.testing.assert_allclose(obs @ frames.los_from_obs(el), los, atol=1e-13)
        # round trip: v → LOS frame → ENU is exact to rounding
        v = rng.normal(size=3)
        np.testing.assert_allclose(los @ (los.T @ v), v, atol=1e-13)
        np.testing.assert_allclose(obs @ (obs.T @ v), v, atol=1e-13)


@pytest.mark.parametrize("angle", [0.0, 0.3, -2.0, np.pi])
def test_elementary_rotations(angle):
    for r in (frames.rot_y(angle), frames.rot_z(angle)):
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-15)
        np.testing.assert_allclose(r @ frames.rot_z(0.0) @ r.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(frames.rot_z(angle) @ frames.rot_z(-angle), np.eye(3), atol=1e-15)
    np.testing.assert_allclose(frames.rot_y(angle) @ frames.rot_y(-angle), np.eye(3), atol=1e-15)


def test_sight_angles_rejects_line_along_axis():
    with pytest.raises(GeometryError):
        frames.sight_angles(np.zeros(3), np.array([0.0, 0.0, 100.0]), frames.layer_basis("up"))


ORIGINS = [
    frames.GeodeticOrigin(47.397742, 8.545594, 488.0),
    frames.GeodeticOrigin(-35.363261, 149.165230, 584.0),
    frames.GeodeticOrigin(69.0, -20.0, 0.0),
]


@pytest.mark.parametrize("origin", ORIGINS)
def test_geodetic_round_trip_under_a_millimetre(origin):
    rng = np.random.default_rng(7)
    enu = rng.uniform([-40e3, -40e3, -500.0], [40e3, 40e3, 12e3], size=(200, 3))
    lat, lon, alt = frames.enu_to_geodetic(enu, origin)
    back = frames.geodetic_to_enu(lat, lon, alt, origin)
    assert np.max(np.linalg.norm(back - enu, axis=1)) < 1e-3


def test_geodetic_scalar_and_array_agree_with_pymap3d():
    origin = ORIGINS[0]
    p = np.array([36560.0, 10500.0, 9567.0])
    lat, lon, alt = frames.enu_to_geodetic(p, origin)
    ref = pymap3d.enu2geodetic(*p, origin.lat_deg, origin.lon_deg, origin.alt_m)
    assert (float(lat), float(lon), float(alt)) == pytest.approx(ref, abs=1e-12)
    batch = frames.enu_to_geodetic(np.stack([p, p]), origin)
    assert batch[0].shape == (2,)
    # one degree of latitude is about 111 km: the origin's north neighbour is ~111 km away
    north = frames.geodetic_to_enu(origin.lat_deg + 1.0, origin.lon_deg, origin.alt_m, origin)
    assert 110e3 < north[1] < 112e3
    assert abs(north[0]) < 1e-6


def test_sight_angles_azimuth_from_e1_toward_e2():
    basis = frames.layer_basis("up")
    for (dx, dy), expected in zip(
        itertools.product([1.0, -1.0], [1.0, -1.0]),
        [np.pi / 4, -np.pi / 4, 3 * np.pi / 4, -3 * np.pi / 4],
        strict=True,
    ):
        az, el = frames.sight_angles(np.zeros(3), np.array([dx, dy, np.sqrt(2.0)]), basis)
        assert az == pytest.approx(expected)
        assert el == pytest.approx(np.pi / 4)
