"""``harness.world.kernels.box_distance`` is ``box_sdf``'s distance, bit for bit: the obstacle
kernel and the collision check's culling use it where they need no gradient, and the optimizer's
results must not depend on which of the two a site calls."""

import numpy as np
from numba import njit

from harness.world.kernels import box_distance, box_sdf
from tests.world.test_kernels import _points, _scene


@njit(cache=False)
def _both(R, c, half, points, full, alone):
    for i in range(points.shape[0]):
        for b in range(half.shape[0]):
            full[b, i] = box_sdf(R, c, half, b, points[i, 0], points[i, 1], points[i, 2])[0]
            alone[b, i] = box_distance(R, c, half, b, points[i, 0], points[i, 1], points[i, 2])


def test_box_distance_is_box_sdf_s_distance():
    scene = _scene()
    arr = scene.arrays()
    points = _points(scene)
    full = np.empty((len(arr.box_half), len(points)))
    alone = np.empty_like(full)
    _both(arr.box_rotation, arr.box_position, arr.box_half, points, full, alone)
    assert np.array_equal(full, alone) and np.array_equal(np.signbit(full), np.signbit(alone))
    assert (full < 0).any() and (full > 0).any(), "the points must reach inside and outside"
    # and called from Python (the function compiled on its own, as the callers link it)
    b = len(arr.box_half) - 1
    p = points[-1]
    assert box_distance(arr.box_rotation, arr.box_position, arr.box_half, b, *p) == full[b, -1]
