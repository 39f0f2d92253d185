"""Geometry's stiff inputs: rays grazing a plane, depth scale and shift fits on degenerate and
contaminated data, a pure-rotation sweep for spherical SfM, a frame without planes for the
segmentation, and inverse-depth priors whose affine map crosses zero."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lhgs.stability.case import Case, Observation


def _grazing() -> Observation:
    from lhgs.init.scaffold.plane_fit import Plane, lift_onto_plane

    plane = Plane(np.array([0.0, 0.0, -1.0]), -2.0, 0.0)  # z = 2 m, normal towards the camera
    angles = np.radians([0.0, 30.0, 60.0, 85.0, 89.9, 89.999])  # from the plane's normal
    rays = np.stack([np.tan(angles), np.zeros_like(angles), np.ones_like(angles)], axis=1)
    depth = lift_onto_plane(rays, plane, min_cos=0.05)
    kept = np.cos(angles) > 0.05
    err = float(np.max(np.abs(depth[kept] - 2.0) / 2.0))
    ok = err < 1e-12 and bool(np.all(np.isnan(depth[~kept])))
    return Observation(f"exact depth within {err:.1e} at up to 85 deg; "
                       f"NaN (skipped) at {int((~kept).sum())} grazing rays", err, ok)


def _fit_constant() -> Observation:
    from lhgs.init.scaffold.depth_alignment import fit_l1_shift, is_singular

    prior, target = np.full(100, 3.0), np.full(100, 2.0)
    singular = is_singular(prior, 0.02)
    shift = fit_l1_shift(prior, target, 1.0)
    ok = singular and abs(shift + 1.0) < 1e-12
    return Observation(f"singular = {singular}; the shift-only fallback gives shift {shift:.6g} (exact: -1)",
                       abs(shift + 1.0), ok)


def _fit_two_pixels() -> Observation:
    from lhgs.init.scaffold.depth_alignment import fit_least_squares, is_singular

    prior, target = np.array([1.0, 3.0]), np.array([2.5, 6.5])  # scale 2, shift 0.5
    scale, shift = fit_least_squares(prior, target)
    err = max(abs(scale - 2.0) / 2.0, abs(shift - 0.5) / 0.5)
    return Observation(f"exact fit (scale {scale:.6g}, shift {shift:.6g}); singular = {is_singular(prior, 0.02)}",
                       err, err < 1e-12 and not is_singular(prior, 0.02))


def _fit_outliers() -> Observation:
    from lhgs.init.scaffold.depth_alignment import fit_l1, fit_least_squares

    rng = np.random.default_rng(0)
    prior = rng.uniform(1.0, 4.0, 2000)
    target = 1.5 * prior + 0.2
    bad = rng.random(2000) < 0.5
    target[bad] += rng.uniform(-3.0, 3.0, int(bad.sum()))
    start = fit_least_squares(prior, target)
    scale, shift = fit_l1(prior, target, start, 30)
    err = max(abs(scale - 1.5) / 1.5, abs(shift - 0.2) / 0.2)
    return Observation(f"L1 (IRLS) recovers scale {scale:.4f}, shift {shift:.4f} under 50 % outliers "
                       f"(least squares: {start[0]:.3f}, {start[1]:.3f})", err, err < 0.05)


def _pure_rotation() -> Observation:
    from lhgs.errors import InitError
    from lhgs.init.sfm.sphere_camera import fit_sphere
    from lhgs.init.sfm.spherical_sfm import check_radius

    yaws = np.radians(np.arange(0, 360, 15))
    viewmats = np.tile(np.eye(4), (len(yaws), 1, 1))
    for k, a in enumerate(yaws):  # rotations about y, all centred at the origin
        viewmats[k, :3, :3] = [[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]]
    _, radius, rms = fit_sphere(viewmats)
    try:
        check_radius(Path("pure-rotation"), radius, radius)
    except InitError as err:
        return Observation(f"InitError: {err}", abs(radius), True)
    return Observation(f"accepted a radius of {radius:.3g} m", abs(radius), False)


def _no_planes() -> Observation:
    from lhgs.init.scaffold.segmentation import SegmentationConfig, segment_planes

    rng = np.random.default_rng(1)
    n = 4000
    points = rng.normal(size=(n, 3)) * 0.5 + np.array([0.0, 0.0, 3.0])  # a scattered cloud
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals *= -np.sign(np.sum(normals * points, axis=1, keepdims=True))  # facing the camera
    seg = segment_planes(points, normals, np.ones(n, bool), SegmentationConfig())
    labels = seg.labels[seg.labels >= 0]
    largest = float(np.bincount(labels).max() / n) if labels.size else 0.0
    return Observation(f"{len(np.unique(labels))} segments; the largest holds {100 * largest:.1f} % of the pixels",
                       largest, largest < 0.2)


def _inverse_crossing() -> Observation:
    from lhgs.data.prior_depth import to_depth

    prior = np.linspace(-0.2, 1.0, 13)  # prior - shift crosses zero
    depth, valid = to_depth(prior, 2.0, 0.1, "inverse")
    expect = prior - 0.1 > 0
    exact = np.where(expect, 2.0 / np.where(expect, prior - 0.1, 1.0), 0.0)
    err = float(np.max(np.abs(depth - exact)))
    ok = bool(np.array_equal(valid, expect)) and err < 1e-12 and np.isfinite(depth).all()
    return Observation(f"{int((~valid).sum())} pixels at or past the pole masked (depth 0); the rest exact", err, ok)


def cases() -> list[Case]:
    return [
        Case("ray-plane intersection at grazing angles", "geometry", "exact where |cos| > 0.05, skipped (NaN) beyond",
             "relative depth error", _grazing),
        Case("depth fit on constant depth", "geometry", "singular detected; shift-only fallback exact", "shift error",
             _fit_constant),
        Case("depth fit on two pixels", "geometry", "exact scale and shift", "relative error", _fit_two_pixels),
        Case("depth fit with 50 % outliers", "geometry", "L1 fit within 5 %", "relative error", _fit_outliers),
        Case("spherical SfM with zero radius (pure rotation)", "init", "a clear InitError", "fitted radius (m)",
             _pure_rotation),
        Case("plane segmentation of a scene with no planes", "init", "no segment holds 20 % of the pixels",
             "largest segment share", _no_planes),
        Case("inverse-depth prior whose affine map crosses zero", "data", "masked pixels, exact elsewhere",
             "depth error (m)", _inverse_crossing),
    ]
