"""The grasp model's input rule: the compiled FPS kernel gives exactly the plain-numpy reference's indices."""
from __future__ import annotations

import numpy as np
import pytest

from activegrasp_env.point_sets import farthest_point_sampling, farthest_point_sampling_reference, fps_exact


@pytest.mark.parametrize("n,k", [(1, 4), (2, 512), (5, 3), (600, 512), (5000, 512), (40000, 64)])
def test_fps_kernel_equals_the_numpy_reference(n, k):
    rng = np.random.default_rng(n)
    pts = rng.normal(size=(n, 3)) * 0.1
    if n > 10:
        pts[::9] = pts[4]  # repeated points: ties between equal distances must go to the first, as np.argmax
        pts[1::13] = np.round(pts[1::13], 2)  # and coarse coordinates give exactly equal distances elsewhere
    a, b = farthest_point_sampling(pts, k), farthest_point_sampling_reference(pts, k)
    assert a.dtype == b.dtype == np.int64
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("fps", [farthest_point_sampling, farthest_point_sampling_reference])
def test_fps_never_repeats_an_index_among_duplicate_points(fps):
    # 8 distinct points, each present 4 times: asking for all 32 must return 32 distinct indices (the old rule
    # re-picked index 0 once only duplicates were left, so a map with cloned Gaussians lost points)
    base = np.random.default_rng(0).normal(size=(8, 3))
    pts = np.repeat(base, 4, axis=0)
    idx = fps(pts, 32)
    assert len(set(idx.tolist())) == 32
    # the first 8 picks are one copy of each distinct point: duplicates only come once every position is taken
    assert len({tuple(p) for p in pts[idx[:8]]}) == 8
    # and a partial pick (8 positions, then 12 duplicates) is distinct too
    assert len(set(fps(pts, 20).tolist())) == 20


def test_fps_kernel_on_a_rendered_cloud():
    from activegrasp_env.world import World

    w = World()
    try:
        w.reset(2)
        v = w.capture()
        for mask in (v.target_mask.astype(bool), ~v.target_mask.astype(bool)):
            pts = v.points_world(mask)
            assert len(pts) > 100
            np.testing.assert_array_equal(farthest_point_sampling(pts, 512), farthest_point_sampling_reference(pts, 512))
    finally:
        w.close()


def test_fps_errors_and_cyclic_fill():
    with pytest.raises(ValueError, match="at least one point"):
        farthest_point_sampling(np.zeros((0, 3)), 3)
    with pytest.raises(ValueError, match="k must be >= 1"):
        farthest_point_sampling(np.zeros((4, 3)), 0)
    order = fps_exact(np.eye(3), 7)
    assert len(order) == 7 and sorted(set(order.tolist())) == [0, 1, 2] and order[3:6].tolist() == order[:3].tolist()
