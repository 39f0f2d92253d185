"""Plane fits and ray-plane lifting: known answers on exact planes, and the compiled lifting
against the numpy arithmetic it replaced, bit for bit."""

from __future__ import annotations

import numpy as np

from lhgs.init.scaffold.plane_fit import Plane, column_sums, fit_plane, lift_onto_plane


def test_points_on_a_plane_give_it_back_facing_the_camera():
    rng = np.random.default_rng(1)
    normal = np.array([0.0, -0.6, -0.8])  # faces the camera at the origin from z = 2.5
    basis = np.linalg.svd(normal[None])[2][1:]  # [2, 3] spanning the plane
    points = rng.normal(size=(500, 2)) @ basis + 2.5 * np.array([0.0, 0.0, 1.0])
    plane = fit_plane(points)
    np.testing.assert_allclose(plane.normal, normal, atol=1e-12)
    assert abs(plane.offset - normal @ [0.0, 0.0, 2.5]) < 1e-12 and plane.rms_m < 1e-12
    weighted = fit_plane(points, np.full(500, 1.0))  # unit weights: the same plane, bit for bit
    assert (np.array_equal(weighted.normal, plane.normal) and weighted.offset == plane.offset
            and weighted.rms_m == plane.rms_m)


def test_noisy_weighted_fit_is_the_total_least_squares_plane():
    rng = np.random.default_rng(3)
    points = (np.c_[rng.uniform(-1, 1, (400, 2)), 3.0 + 0.01 * rng.normal(size=400)]
              + [0.0, 0.0, 0.2] * rng.uniform(-1, 1, (400, 1)))
    weights = rng.uniform(0.1, 2.0, 400)
    plane = fit_plane(points, weights)
    centroid = (weights[:, None] * points).sum(0) / weights.sum()
    _, sing, vt = np.linalg.svd(np.sqrt(weights)[:, None] * (points - centroid))  # the closed form
    np.testing.assert_allclose(plane.normal, -np.sign(vt[2] @ centroid) * vt[2], atol=1e-12)
    assert abs(plane.offset - plane.normal @ centroid) < 1e-12
    assert abs(plane.rms_m - sing[2] / np.sqrt(weights.sum())) < 1e-12


def _reference_lift(rays, plane, min_cos):
    n_dot_r = rays @ plane.normal
    cos = np.abs(n_dot_r) / np.linalg.norm(rays, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = plane.offset / n_dot_r
    return np.where((cos > min_cos) & (depth > 0), depth, np.nan)


def test_lifting_matches_the_array_arithmetic_bit_for_bit():
    rng = np.random.default_rng(2)
    rays = np.c_[rng.uniform(-1.5, 1.5, (5000, 2)), np.ones(5000)]
    rays[::11] = [1.0, 0.0, 0.0]  # parallel to the plane below: n . d = 0
    plane = Plane(np.array([0.0, 0.6, -0.8]), -1.7, 0.0)
    lifted = lift_onto_plane(rays, plane, 0.05)
    assert np.array_equal(lifted, _reference_lift(rays, plane, 0.05), equal_nan=True)
    assert np.isnan(lifted[::11]).all() and np.isfinite(lifted).any()
    np.testing.assert_allclose((rays * lifted[:, None])[np.isfinite(lifted)] @ plane.normal, plane.offset)


def test_column_sums_match_numpy_bit_for_bit():
    rng = np.random.default_rng(3)
    for rows in (0, 1, 2, 9, 5000):
        a = rng.normal(size=(rows, 3)) * 10.0 ** rng.uniform(-4, 4, (rows, 3))
        np.testing.assert_array_equal(column_sums(a), a.sum(0))


def _wall_with_objects(*shares: float):
    """Rays, depths and normals of an oblique wall (n . X = -2.5) with layers 30, 60, ... cm in
    front of it over the given shares of the pixels, whose normals face the same way; and the
    layer of each pixel (0: the wall)."""
    rng = np.random.default_rng(4)
    n = 2000
    rays = np.column_stack([rng.uniform(-0.6, 0.6, n), rng.uniform(-0.45, 0.45, n), np.ones(n)])
    normal = np.array([0.2, 0.0, -1.0]) / np.linalg.norm([0.2, 0.0, -1.0])
    depth = -2.5 / (rays @ normal)
    layer = np.zeros(n, dtype=np.int64)
    start = 0
    for k, share in enumerate(shares, start=1):
        layer[start : start + int(share * n)] = k
        start += int(share * n)
    depth -= 0.3 * layer
    return rays, depth, np.tile(normal, (n, 1)), normal, layer


def test_trimmed_fit_keeps_the_wall_and_leaves_the_object_off_it():
    from lhgs.init.scaffold.lifting import PlaneConfig, accepted_plane

    rays, depth, normals, normal, layer = _wall_with_objects(0.35)
    found = accepted_plane(rays, normals, depth, PlaneConfig())
    assert found is not None
    plane, on = found
    np.testing.assert_allclose(plane.normal, normal, atol=1e-9)
    assert abs(plane.offset + 2.5) < 1e-9
    assert np.array_equal(on, layer == 0)  # 30 cm is 12 % of the depth: far outside the 2.5 % tolerance
    # Three layers of a third each: no surface holds half the segment, so it has no plane.
    rays, depth, normals, _, _ = _wall_with_objects(0.33, 0.33)
    assert accepted_plane(rays, normals, depth, PlaneConfig()) is None
