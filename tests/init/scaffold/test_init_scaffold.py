"""Plane scaffold on the analytic box room: exact recovery, per-frame affine recovery, and the
defined outcome of each stiff case."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lhgs.errors import CaptureError
from lhgs.geometry.convention import invert_rigid
from lhgs.init.scaffold.assembly import PlaneScaffold
from lhgs.init.scaffold.lifting import PlaneConfig
from lhgs.init.scaffold.segmentation import SegmentationConfig
from lhgs.registry import entries
from tests.fixtures.analytic_room import BOX_PLANES, EXACT_PRIOR_SHIFTS, box_distance, box_plane_ids, write_room


@pytest.fixture(scope="module")
def exact(tmp_path_factory):
    # Exact metric priors, declared so (as a LiDAR capture's): the parallax cannot improve on
    # them and they keep their scale; undeclared, the search's minimum sits 0.05 % off (1 mm).
    capture = write_room(tmp_path_factory.mktemp("box"))
    return capture, PlaneScaffold().run(capture)


def test_registered():
    assert entries("init")["plane_scaffold"] is PlaneScaffold


def test_exact_priors_recover_planes_to_a_millimetre(exact):
    _, result = exact
    cloud, stats = result.points, result.stats
    assert stats["mode"] == "planes" and stats["planes"] >= 24
    dist = box_distance(cloud.means.astype(np.float64))
    assert np.percentile(dist, 99) < 1e-3
    on_plane = cloud.plane_ids >= 0
    assert on_plane.mean() > 0.95
    # Each fitted plane: its points' mean offset and their normals match the wall they lie on.
    walls = box_plane_ids(cloud.means.astype(np.float64))
    normals = np.stack([n for n, _ in BOX_PLANES])
    for pid in np.unique(cloud.plane_ids[on_plane]):
        sel = cloud.plane_ids == pid
        wall = np.bincount(walls[sel]).argmax()
        n, d = BOX_PLANES[wall]
        assert abs(float(np.mean(cloud.means[sel] @ n)) - d) < 1e-3
        assert np.degrees(np.arccos(np.clip(cloud.normals[sel][0] @ normals[wall], -1, 1))) < 0.5


def test_only_new_pixels_add_points(exact):
    capture, result = exact
    per_frame = np.bincount(result.points.frame_ids, minlength=len(capture))
    pixels = capture.frames[0].intrinsics.width * capture.frames[0].intrinsics.height
    assert per_frame[0] == pixels  # the first frame adds everything
    # A 15-degree step of a 90-degree view reveals about a sixth of the next frame.
    assert np.all(per_frame[1:] < 0.3 * pixels)
    assert len(result.points) < 0.3 * pixels * len(capture)


def test_per_frame_affine_priors_are_recovered(tmp_path):
    # The generator's default per-frame prior ranges: scale log-uniform in [0.5, 2], shift in [-0.5, 0.5].
    rng = np.random.default_rng(1)
    # Frame 0's prior is metric here (the other frames' scales are relative to it); the metric
    # search places the one global factor, and every frame's affine must be undone exactly.
    scales = np.r_[1.0, np.exp(rng.uniform(np.log(0.5), np.log(2.0), 23))]
    shifts = np.r_[0.0, rng.uniform(-0.5, 0.5, 23)]
    capture = write_room(tmp_path, prior_depth=lambda i, z: scales[i] * z + shifts[i])
    stats = PlaneScaffold(planar_shift=EXACT_PRIOR_SHIFTS).run(capture).stats
    alpha = 1.0 / scales
    beta = -shifts / scales
    ok = [k for k, i in enumerate(stats["frame_indices"]) if str(i) not in stats["fallback_frames"]]
    assert len(ok) >= 20
    # Exact affine priors: recovered to 1e-3 relative (the accumulated pixel-centre error) about
    # one global factor that the search resolves to 0.5 % (its bracket; measured 0.11 %).
    ratio = np.array(stats["frame_scale"])[ok] / alpha[ok]
    assert np.median(ratio) == pytest.approx(1.0, abs=5e-3)
    np.testing.assert_allclose(ratio / np.median(ratio), 1.0, rtol=1e-3)
    np.testing.assert_allclose(np.array(stats["frame_shift"])[ok], np.median(ratio) * beta[ok], atol=3e-3)
    # At the default threshold the frames facing a wall have no planar shift (11 of 24 here) and
    # their pairs place them relative to the others: to 1.5 % (measured 0.64 % at most, 0.14 %
    # median). The global factor is then unobservable (the profile within its min_gain) and
    # stays the priors' own on the median frame, 3.8 % from this capture's metric frame 0.
    default = PlaneScaffold().run(capture).stats
    assert default["frames_without_planar_shift"] > stats["frames_without_planar_shift"]
    ratio = np.array(default["frame_scale"])[ok] / alpha[ok]
    errors = np.abs(ratio / np.median(ratio) - 1.0)
    assert errors.max() < 0.015 and np.median(errors) < 0.006


def test_frame_without_overlap_keeps_previous_alignment(tmp_path):
    yaws = np.radians(np.r_[np.arange(0, 120, 15), 230.0])
    capture = write_room(tmp_path, yaws_rad=yaws)
    result = PlaneScaffold().run(capture)
    assert result.stats["fallback_frames"]["8"] == "low_overlap"
    assert result.stats["fallback_count"] == len(result.stats["fallback_frames"])
    assert result.stats["frame_scale"][-1] == result.stats["frame_scale"][-2]
    last = result.points.frame_ids == 8
    assert last.sum() > 0 and np.percentile(box_distance(result.points.means[last].astype(np.float64)), 99) < 1e-3


def test_constant_prior_is_a_singular_fit(tmp_path):
    capture = write_room(tmp_path, n_frames=12, prior_depth=lambda i, z: np.full_like(z, 2.0) if i == 5 else z)
    stats = PlaneScaffold().run(capture).stats
    assert stats["fallback_frames"]["5"] == "singular"
    k = stats["frame_indices"].index(5)
    assert stats["frame_scale"][k] == stats["frame_scale"][k - 1]  # scale kept, shift refitted
    assert np.isfinite(stats["frame_shift"][k])


def test_grazing_rays_are_skipped(tmp_path):
    capture = write_room(tmp_path, n_frames=12)
    cfg = PlaneScaffold(planes=PlaneConfig(min_incidence_cos=0.5))
    result = cfg.run(capture)
    assert result.stats["grazing_pixels"] > 0
    cloud = result.points
    on_plane = cloud.plane_ids >= 0
    centres = invert_rigid(capture.viewmats())[cloud.frame_ids[on_plane], :3, 3]
    rays = cloud.means[on_plane] - centres
    cos = np.abs((rays * cloud.normals[on_plane]).sum(1)) / np.linalg.norm(rays, axis=1)
    assert cos.min() > 0.5 - 1e-4


def test_tiny_segments_leave_plane_free_points(tmp_path):
    capture = write_room(tmp_path, n_frames=12)
    cfg = PlaneScaffold(segmentation=SegmentationConfig(min_segment_fraction=0.08))
    result = cfg.run(capture)
    assert result.stats["tiny_segments"] > 0
    free = result.points.plane_ids < 0
    assert free.any() and np.isnan(result.points.normals[free]).all()
    assert np.percentile(box_distance(result.points.means.astype(np.float64)), 99) < 2e-3


def test_nonpositive_prior_pixels_are_skipped(tmp_path):
    def holes(i, z):
        out = z.copy()
        if i == 3:
            out[:10, :10] = 0.0
            out[20:30, 40:50] = -1.0
        return out

    capture = write_room(tmp_path, n_frames=12, prior_depth=holes)
    result = PlaneScaffold().run(capture)
    assert result.stats["nonpositive_prior_pixels"] == 200
    # The holes cut frame 3's wall segment, whose plane then rests on fewer pixels: 3 mm.
    assert np.percentile(box_distance(result.points.means.astype(np.float64)), 99) < 3e-3


def test_first_frame_without_positive_prior_is_an_error(tmp_path):
    capture = write_room(tmp_path, n_frames=4, prior_depth=lambda i, z: -z if i == 0 else z)
    with pytest.raises(CaptureError, match="prior_depth_file_path"):
        PlaneScaffold().run(capture)


def test_nan_prior_names_the_file(tmp_path):
    capture = write_room(tmp_path, n_frames=4,
                         prior_depth=lambda i, z: (np.where(np.arange(z.size).reshape(z.shape) == 7, np.nan, z)
                                                   if i == 2 else z))
    with pytest.raises(CaptureError, match=r"priors/depth/0002\.npy"):
        PlaneScaffold().run(capture)


def test_room_without_planes_degrades_to_per_frame_alignment(tmp_path):
    capture = write_room(tmp_path, n_frames=12, scene="sphere")
    result = PlaneScaffold().run(capture)
    stats = result.stats
    assert stats["planes"] == 0 and stats["mode"] == "per_frame_alignment"
    assert any("per-frame" in w for w in stats["warnings"])
    assert (result.points.plane_ids == -1).all()
    radius = np.linalg.norm(result.points.means.astype(np.float64), axis=1)
    assert np.percentile(np.abs(radius - 1.0), 99) < 1e-3


def test_downsampling_meets_the_target(exact):
    capture, _ = exact
    result = dataclasses.replace(PlaneScaffold(), target_points=5000).run(capture)
    assert 4000 < len(result.points) <= 5000
    assert result.stats["voxel_size_m"] > 0
    assert np.percentile(box_distance(result.points.means.astype(np.float64)), 99) < 1e-3
