"""goal_radius: min over left/right of consecutive collision-free yaw neighbours, wrapping around."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from harness_plugins.features.minimal import goal_radius


def test_known_radii():
    #          0     1     2     3     4      5     6     7
    free = [True, True, True, True, False, True, True, False]
    radius = goal_radius(np.array(free), np.array([0, 1, 2, 3, 5, 6]))
    # sample 0: left wraps to 7 (blocked) -> 0; sample 2: left 2, right 1 -> 1
    np.testing.assert_array_equal(radius, [0, 1, 1, 0, 0, 0])


def test_wraps_around():
    free = np.array([True, True, False, False, False, True, True, True])
    # sample 7: right wraps to 0, 1 (two free), left 6, 5 (two free) -> 2
    assert goal_radius(free, np.array([7]))[0] == 2
    assert goal_radius(free, np.array([0]))[0] == 1


def test_fully_free_circle_and_isolated_sample():
    assert goal_radius(np.ones(16, bool), np.array([0, 9])).tolist() == [15, 15]
    free = np.zeros(16, bool)
    free[4] = True
    assert goal_radius(free, np.array([4]))[0] == 0


@given(st.lists(st.booleans(), min_size=1, max_size=40), st.integers(0, 39))
def test_symmetric_under_reversal(free, k):
    free = np.array(free)
    k = k % len(free)
    free[k] = True
    mirrored = free[::-1]
    assert goal_radius(free, np.array([k]))[0] == goal_radius(mirrored, np.array([len(free) - 1 - k]))[0]
