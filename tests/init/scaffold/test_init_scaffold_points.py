"""The scaffold's growing point buffers: after any sequence of frames they hold exactly the
points and normals of the cloud, in order."""

from __future__ import annotations

import numpy as np

from lhgs.init.scaffold.lifting import FrameLift
from lhgs.init.scaffold.points import ScaffoldPoints


def test_buffers_hold_every_added_point_in_order():
    rng = np.random.default_rng(4)
    points = ScaffoldPoints()
    pixels = 50
    rays = np.c_[rng.uniform(-0.5, 0.5, (pixels, 2)), np.ones(pixels)]
    for frame, count in enumerate([7, 0, 40, 13, 50, 1]):  # growth past each doubling
        normals = rng.normal(size=(pixels, 3))
        normals[::3] = np.nan
        lift = FrameLift(rng.uniform(1.0, 3.0, pixels), normals, np.where(np.isnan(normals[:, 0]), -1, 0), planes=1)
        new = np.zeros(pixels, bool)
        new[rng.choice(pixels, count, replace=False)] = True
        viewmat = np.eye(4)
        viewmat[:3, 3] = rng.normal(size=3)
        points.add(lift, new, rays, viewmat, rng.random((pixels, 3)), frame)
    cloud = points.cloud()
    assert len(points.means()) == len(cloud) == 111
    np.testing.assert_array_equal(points.means().astype(np.float32), cloud.means)
    np.testing.assert_array_equal(points.normals().astype(np.float32), cloud.normals)
