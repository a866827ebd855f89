"""render_points against a naive per-point z-buffer loop; orbit_extrinsics as a rigid turn about a point."""

from __future__ import annotations

import numpy as np
import pytest

from mvsblocks.apps.report import orbit_extrinsics, render_points


def _naive(points, colors, K, E, height, width, radius):
    """One point at a time, keeping the nearest per pixel (no depth cue)."""
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    zbuf = np.full((height, width), np.inf)
    for p, c in zip(points, colors):
        x = E[:3, :3] @ p + E[:3, 3]
        if x[2] <= 0:
            continue
        u, v = int(np.rint(K[0, 0] * x[0] / x[2] + K[0, 2])), int(np.rint(K[1, 1] * x[1] / x[2] + K[1, 2]))
        for dv in range(-radius, radius + 1):
            for du in range(-radius, radius + 1):
                if 0 <= v + dv < height and 0 <= u + du < width and x[2] < zbuf[v + dv, u + du]:
                    zbuf[v + dv, u + du] = x[2]
                    image[v + dv, u + du] = c
    return image


@pytest.mark.parametrize("radius", [0, 1, 2])
def test_matches_a_naive_z_buffer(radius):
    rng = np.random.default_rng(0)
    points = rng.uniform([-1, -1, 2], [1, 1, 6], size=(400, 3))
    points[:5, 2] = -1.0  # behind the camera: never drawn
    colors = rng.integers(0, 256, size=(400, 3)).astype(np.uint8)
    K = np.array([[20.0, 0, 15.5], [0, 20, 11.5], [0, 0, 1]])
    E = np.eye(4)
    E[:3, 3] = [0.1, -0.2, 0.5]
    expected = _naive(points, colors, K, E, 24, 32, radius)
    order = rng.permutation(400)  # the result does not depend on the order of the points
    got = render_points(points[order], colors[order], K, E, 24, 32, radius=radius, depth_cue=0.0)
    np.testing.assert_array_equal(got, expected)


def test_depth_cue_darkens_far_points_only():
    K = np.array([[10.0, 0, 4], [0, 10, 4], [0, 0, 1]])
    points = np.array([[0.0, 0, 1], [2.0, 0, 20]])  # near at the centre, far at column 4 + 10 * 2 / 20
    colors = np.full((2, 3), 200, dtype=np.uint8)
    image = render_points(points, colors, K, np.eye(4), 9, 9, radius=0, depth_cue=0.5)
    assert image[4, 4].tolist() == [200] * 3 and image[4, 5].tolist() == [100] * 3


def test_empty_and_bad_inputs():
    K, E = np.eye(3), np.eye(4)
    empty = render_points(np.zeros((0, 3)), np.zeros((0, 3), np.uint8), K, E, 4, 5, background=(1, 2, 3))
    assert empty.shape == (4, 5, 3) and (empty == [1, 2, 3]).all()
    with pytest.raises(ValueError, match=r"`points` must have shape \(N, 3\)"):
        render_points(np.zeros((3, 2)), np.zeros((3, 3)), K, E, 4, 5)
    with pytest.raises(ValueError, match=r"`colors` must have shape \(3, 3\)"):
        render_points(np.zeros((3, 3)), np.zeros((2, 3)), K, E, 4, 5)


def test_orbit_is_a_rigid_turn_about_the_centre():
    rng = np.random.default_rng(1)
    E = np.eye(4)
    E[:3, :3], _ = np.linalg.qr(rng.normal(size=(3, 3)))
    E[:3, :3] *= np.sign(np.linalg.det(E[:3, :3]))
    E[:3, 3] = rng.normal(size=3)
    center = rng.normal(size=3)
    np.testing.assert_allclose(orbit_extrinsics(E, center, 0.0), E, atol=1e-12)
    np.testing.assert_allclose(orbit_extrinsics(E, center, 360.0), E, atol=1e-12)
    turned = orbit_extrinsics(E, center, 30.0)
    R = turned[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # the centre keeps its camera coordinates; the camera's vertical axis is kept
    np.testing.assert_allclose(turned[:3, :3] @ center + turned[:3, 3], E[:3, :3] @ center + E[:3, 3], atol=1e-12)
    np.testing.assert_allclose(R[1], E[1, :3], atol=1e-12)
    twice = orbit_extrinsics(orbit_extrinsics(E, center, 10.0), center, 20.0)
    np.testing.assert_allclose(twice, turned, atol=1e-12)
