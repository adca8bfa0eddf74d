"""Centring grasps on the target points between the fingers: known answers on a cylinder, limits, the policy option."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from policies.grasping.centring import CentringConfig, centre_grasps, demoted, finger_hits

TOP_DOWN = torch.tensor([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])  # columns: x across the fingers, y closing, z approach (down)
SIDE = torch.tensor([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # approach along world +x, closing along world y


def _cylinder(radius=0.033, height=0.12, n=4000, seed=0):
    g = torch.Generator().manual_seed(seed)
    th, z = torch.rand(n, generator=g) * 2 * math.pi, torch.rand(n, generator=g) * height
    return torch.stack([radius * torch.cos(th), radius * torch.sin(th), z], 1)


def _poses(rotations, positions):
    T = torch.eye(4).repeat(len(positions), 1, 1)
    T[:, :3, :3] = torch.stack(rotations)
    T[:, :3, 3] = torch.tensor(positions)
    return T


def test_off_axis_grasps_on_a_can_move_to_its_axis_without_turning():
    pts = _cylinder()
    T = _poses([TOP_DOWN, TOP_DOWN, SIDE, SIDE], [[0.02, 0.0, 0.12], [-0.015, 0.01, 0.12], [0.0, 0.02, 0.06], [0.0, 0.0, 0.06]])
    out = centre_grasps(T, torch.full((4,), 0.08), pts, CentringConfig(axes=(0, 1)))
    assert torch.equal(out[:, :3, :3], T[:, :3, :3])  # orientation kept
    xy = out[:, :2, 3]
    assert xy[:3].abs().max() < 2e-3, xy  # the chord grasps now close through the axis (world x, y ~ 0)
    assert torch.allclose(out[:2, 2, 3], T[:2, 2, 3])  # a top-down grasp does not move along its approach
    assert torch.allclose(out[3, :3, 3], T[3, :3, 3], atol=2e-3)  # already centred: stays (within the midrange's noise)
    x_only = centre_grasps(T, torch.full((4,), 0.08), pts)  # the default: across the fingers only
    assert abs(float(x_only[0, 0, 3])) < 2e-3 and float(x_only[1, 1, 3]) == pytest.approx(0.01)
    assert float(x_only[2, 1, 3]) == pytest.approx(0.02)  # the side grasp's offset is along its closing axis: kept


def test_grasps_far_from_the_points_and_limits_are_respected():
    pts = _cylinder()
    far = _poses([TOP_DOWN], [[0.5, 0.5, 0.12]])  # no target point between the fingers
    assert torch.equal(centre_grasps(far, torch.full((1,), 0.08), pts), far)
    T = _poses([TOP_DOWN], [[0.03, 0.0, 0.12]])
    out = centre_grasps(T, torch.full((1,), 0.08), pts, CentringConfig(max_shift=0.01))
    assert (out[0, :3, 3] - T[0, :3, 3]).norm() == pytest.approx(0.01, abs=1e-6)
    only_y = centre_grasps(_poses([TOP_DOWN], [[0.02, 0.01, 0.12]]), torch.full((1,), 0.08), pts, CentringConfig(axes=(1,)))
    assert only_y[0, 0, 3] == pytest.approx(0.02) and abs(float(only_y[0, 1, 3])) < 2e-3


def test_a_move_that_runs_a_finger_into_a_neighbour_is_flagged():
    can = _cylinder(radius=0.02)
    g = torch.Generator().manual_seed(1)
    post = torch.tensor([0.0, 0.05, 0.12]) + (torch.rand(200, 3, generator=g) - 0.5) * 0.008  # a neighbour beside the
    T = _poses([TOP_DOWN, TOP_DOWN], [[0.02, 0.0, 0.12], [-0.02, 0.0, 0.06]])  # can, where a centred finger comes down
    w = torch.full((2,), 0.08)
    assert finger_hits(T, w, post).tolist() == [0, 0]
    moved = centre_grasps(T, w, can)
    assert moved[:, :2, 3].abs().max() < 2e-3  # both chord grasps centred on the can's axis...
    assert finger_hits(moved, w, post).tolist()[0] > 0
    assert demoted(T, moved, w, torch.cat([can, post])).tolist() == [True, False]  # ...the first into the post
    tilted = _poses([SIDE], [[0.0, 0.0, 0.13]])  # a side grasp above the can's top: centring moves it down, onto it
    moved = centre_grasps(tilted, w[:1], can)
    assert float(moved[0, 2, 3]) < 0.13 - 0.005 and demoted(tilted, moved, w[:1], post).tolist() == [True]


def test_bad_arguments_are_clear_errors():
    with pytest.raises(ValueError, match="window > 0"):
        CentringConfig(window=0)
    with pytest.raises(ValueError, match="pad_z"):
        CentringConfig(pad_z=(0.01, -0.04))
    with pytest.raises(ValueError, match="axes"):
        CentringConfig(axes=(2,))
    with pytest.raises(ValueError, match=r"T \(G, 4, 4\)"):
        centre_grasps(torch.eye(4), torch.ones(1), _cylinder())
    with pytest.raises(ValueError, match=r"target_points \(M, 3\)"):
        centre_grasps(torch.eye(4)[None], torch.ones(1), torch.zeros(5, 4))


def test_ebm_policy_option_moves_grasps_and_scores_the_moved_ones():
    from activegrasp_env.point_sets import model_input_points
    from policies.grasping.ebm.model import GraspEnergyModel
    from policies.grasping.ebm.network import NetworkConfig
    from policies.grasping.ebm.policy import EBMGraspPolicy
    from policies.grasping.ebm.sampler import SamplerConfig

    torch.manual_seed(0)
    model = GraspEnergyModel(NetworkConfig(channels=8, hidden=32)).eval()
    rng = np.random.default_rng(0)
    tgt = _cylinder().numpy() + [0.5, 0.0, 0.3]  # well above the action space's lowest z (-0.1 m): every grasp is kept
    pts = model_input_points(tgt, rng.normal(size=(300, 3)) * 0.1 + [0.5, 0, 0.3])
    sampler = SamplerConfig(num_grasps=32, levels=3, steps_per_level=1, refine_steps=1)
    plain, centred = EBMGraspPolicy(model, sampler), EBMGraspPolicy(model, sampler, centring=True)
    r0, p0 = plain.from_points(pts, 32, seed=0)
    r1, p1 = centred.from_points(pts, 32, seed=0)
    assert np.isfinite(r0).all() and np.isfinite(r1).all()
    assert not np.allclose(r0[:, :3], r1[:, :3])  # moved...
    key = lambda r: np.round(r[:, 3:], 6).tolist()  # ...but the same set of orientations (ranked anew)
    assert sorted(key(r0)) == sorted(key(r1))
    np.testing.assert_allclose(centred.score(pts, r1), p1, rtol=1e-5)  # p_S is the model's for the moved grasps
    # demotion checked a chunk at a time gives the first rows of checking every grasp
    g = torch.Generator().manual_seed(3)
    T = _poses([TOP_DOWN] * 300, (torch.rand(300, 3, generator=g) * 0.1 - 0.05 + torch.tensor([0.0, 0.0, 0.1])).tolist())
    moved, wid = centre_grasps(T, torch.full((300,), 0.08), pts_can := _cylinder()), torch.full((300,), 0.08)
    order = torch.randperm(300, generator=g)
    bad = demoted(T, moved, wid, pts_can)
    full = torch.cat([order[~bad[order]], order[bad[order]]])
    assert 0 < int(bad.sum()) < 300
    for k in (1, 16, 100, 299):
        assert torch.equal(centred._demote(order, T, moved, wid, pts_can, k, chunk=7)[0][:k], full[:k])
    with pytest.raises(TypeError, match="centring must be a CentringConfig"):
        EBMGraspPolicy(model, sampler, centring="yes")
