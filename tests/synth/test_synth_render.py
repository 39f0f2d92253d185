"""The ray caster against closed-form answers: intersections, z-depth, irradiance, shadows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lhgs.synth import box_room, phone_intrinsics, render_view
from lhgs.synth.phone.sweep import look_outward
from lhgs.synth.render import sample_offsets, shade
from lhgs.synth.room.furniture import ceiling_panel, room_shell
from lhgs.synth.room.materials import palette
from lhgs.synth.room.primitives import Box, Cylinder, Sphere
from lhgs.synth.room.raycast import closest_hit, safe_inverse
from lhgs.synth.room.scene import Scene


def rays(o, d):
    return np.asarray(o, np.float32).T.copy(), np.asarray(d, np.float32).T.copy()


def test_sphere_cylinder_box_hits_match_closed_form():
    o, d = rays([[0, 0, 0], [0, 0, 0], [0, 5, 0]], [[0, 0, -2], [0, 1, -1], [0, -1, 0]])
    inv = safe_inverse(d)
    # Unit-radius sphere 5 m ahead: entry at 4 m, i.e. t = 2 for a direction of length 2.
    t = Sphere((0, 0, -5), 1.0, "m", "s").hit_t(o, d, inv)
    assert t[0] == pytest.approx(2.0, rel=1e-6) and math.isinf(t[1])
    # Vertical cylinder of radius 0.5 around x = z = 0, from y = 0 to 1: the downward ray
    # from y = 5 enters through the top cap at t = 4.
    cyl = Cylinder((0.0, 0.0), 0.5, 0.0, 1.0, "m", "c").hit_t(o, d, inv)
    assert cyl[2] == pytest.approx(4.0, rel=1e-6)
    # Box spanning z in [-3, -2]: the first ray enters its near face at z = -2 (t = 1).
    box = Box((-1, -1, -3), (1, 1, -2), "m", "b").hit_t(o, d, inv)
    assert box[0] == pytest.approx(1.0, rel=1e-6)
    # The 45-degree ray (y = -z) meets the plane z = -2 at y = 2, above the box: a miss.
    assert math.isinf(box[1])


def test_box_normals_and_closest_hit_order():
    near, far = Box((-1, -1, -3), (1, 1, -2), "m", "near"), Sphere((0, 0, -6), 1.0, "m", "far")
    o, d = rays([[0, 0, 0]], [[0, 0, -1]])
    t, ids = closest_hit([far, near], o, d)
    assert ids[0] == 1 and t[0] == pytest.approx(2.0)
    n = near.normal_at(np.float32([[0.0], [0.0], [-2.0]]))
    np.testing.assert_array_equal(n[:, 0], [0, 0, 1])


def test_fronto_parallel_wall_has_constant_z_depth():
    scene = box_room(textured=False)
    X, Y, Z = scene.room_size_m
    eye = np.array([X / 2, 1.5, Z / 2])
    c2w = look_outward(eye, np.array([0.0, 0.0, -1.0]))
    view = render_view(scene, c2w, phone_intrinsics(64, 48, 65.0))
    wall = view.object_id == scene.object_names().index("wall_z0")
    assert wall.mean() > 0.5
    # z-depth (not ray length) of a wall facing the camera is its distance everywhere.
    np.testing.assert_allclose(view.depth_z_m[wall], Z / 2, rtol=1e-5)
    np.testing.assert_allclose(view.normal_gl[wall], np.broadcast_to([0, 0, 1], (wall.sum(), 3)), atol=1e-6)


def _point_below_square_light(half_m: float, height_m: float) -> float:
    """Irradiance per unit radiance below the centre of a 2a x 2a Lambertian square at
    height h: four corner rectangles, each pi * F with the standard corner form factor."""
    X = Y = half_m / height_m
    f = (X / math.sqrt(1 + X * X) * math.atan(Y / math.sqrt(1 + X * X))
         + Y / math.sqrt(1 + Y * Y) * math.atan(X / math.sqrt(1 + Y * Y))) / (2 * math.pi)
    return 4 * math.pi * f


def _lit_room(blocker: bool) -> Scene:
    size = (4.0, 3.0, 4.0)
    panel, light = ceiling_panel(size, (2.0, 2.0), 0.3, (10.0, 10.0, 10.0))
    objects = (panel,) + ((Box((1.8, 1.5, 1.8), (2.2, 1.6, 2.2), "paint_grey", "blocker"),) if blocker else ())
    walls = dict.fromkeys(("x0", "x1", "z0", "z1"), "paint_white")
    return Scene("lit", size, room_shell(size, walls, "paint_white", "paint_white"), objects, palette({}), (light,),
                 (2.0, 1.5, 2.0), 0.2)


@pytest.mark.parametrize("blocker", [False, True])
def test_floor_radiance_below_a_ceiling_light(blocker):
    scene = _lit_room(blocker)
    spp = 64
    o, d = rays([[2.0, 1.0, 2.0]], [[0.0, -1.0, 0.0]])
    radiance = np.mean([shade(scene, o, d, k, spp)[:, 0] for k in range(spp)], axis=0)
    albedo = np.float32(scene.materials["paint_white"].albedo)
    ambient = albedo * np.float32(scene.ambient)
    if blocker:
        np.testing.assert_allclose(radiance, ambient, rtol=1e-6)
    else:
        h = scene.room_size_m[1] - 2e-3
        expected = albedo / math.pi * 10.0 * _point_below_square_light(0.3, h) + ambient
        np.testing.assert_allclose(radiance, expected, rtol=0.01)


def test_sample_offsets_are_stratified():
    offsets = sample_offsets(16)
    cells = np.floor(offsets * 4).astype(int)
    assert len({tuple(c) for c in cells}) == 16
    with pytest.raises(ValueError, match="square"):
        sample_offsets(5)


def test_chunked_rendering_equals_one_chunk():
    scene = box_room()
    X, Y, Z = scene.room_size_m
    c2w = look_outward(np.array([X / 2, 1.5, Z / 2]), np.array([1.0, 0.1, -1.0]))
    intr = phone_intrinsics(40, 30, 65.0)
    whole, chunked = render_view(scene, c2w, intr, chunk_rays=1 << 16), render_view(scene, c2w, intr, chunk_rays=40 * 7)
    for a, b in zip((whole.radiance, whole.depth_z_m, whole.normal_gl, whole.object_id),
                    (chunked.radiance, chunked.depth_z_m, chunked.normal_gl, chunked.object_id)):
        np.testing.assert_array_equal(a, b)
