"""The friction-cone check on the observed surface: known angles on a turned box, the observed normals of a view,
the policy option (same grasps, those past the cone ranked last), bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from policies.grasping.contact import ContactCheckConfig, contact_angles, observed_surface, over_cone

SIDE = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # approach along world +x, closing along world y, x across = world z


def _turned_box(alpha_deg: float, half=(0.06, 0.025, 0.05), n=6000, seed=0):
    """Surface points and outward normals of a box (half extents) centred at the origin, turned by alpha about world x
    (so its long faces' normals lie alpha from world y in the y-z plane)."""
    rng = np.random.default_rng(seed)
    h = np.asarray(half)
    pts, nrm = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = rng.uniform(-h, h, size=(n // 6, 3))
            p[:, axis] = sign * h[axis]
            q = np.zeros(3)
            q[axis] = sign
            pts.append(p)
            nrm.append(np.repeat(q[None], len(p), 0))
    a = math.radians(alpha_deg)
    R = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    # the box's long (x) extent along world z, so the side grasp's pads (narrow in world z) meet a long face
    swap = np.array([[0.0, 0, 1], [0, 1, 0], [1, 0, 0]])
    M = R @ swap
    return np.concatenate(pts) @ M.T, np.concatenate(nrm) @ M.T


def _side_grasp(x=0.0):
    T = np.eye(4)
    T[:3, :3] = SIDE
    T[:3, 3] = [x, 0.0, 0.0]
    return T[None]


@pytest.mark.parametrize("alpha", [0.0, 20.0, 35.0, 55.0])
def test_the_contact_angle_of_a_turned_box_is_its_turn(alpha):
    pts, nrm = _turned_box(alpha)
    a = contact_angles(_side_grasp(), np.array([0.08]), pts, nrm)
    assert a[0] == pytest.approx(alpha, abs=1.0)
    assert bool(over_cone(_side_grasp(), np.array([0.08]), (pts, nrm))[0]) == (alpha > math.degrees(math.atan(0.9)))


def test_no_points_between_the_pads_is_no_angle_and_no_demotion():
    pts, nrm = _turned_box(60.0)
    far = _side_grasp(x=0.5)  # the pads sweep nothing
    assert np.isnan(contact_angles(far, np.array([0.08]), pts, nrm)).all()
    assert not over_cone(far, np.array([0.08]), (pts, nrm)).any()
    assert np.isnan(contact_angles(_side_grasp(), np.array([0.08]), np.zeros((0, 3)), np.zeros((0, 3)))).all()


def test_observed_normals_of_a_table_seen_from_above_point_up():
    from activegrasp_env.geometry import look_at
    from activegrasp_env.types import CameraIntrinsics, RGBDView

    k = CameraIntrinsics.from_fov(64, 64, 60.0)
    pose = look_at(np.array([0.0, 0.0, 0.4]), np.zeros(3), up=(1.0, 0.0, 0.0))
    depth = np.full((64, 64), 0.4, np.float32)
    mask = np.zeros((64, 64), bool)
    mask[16:48, 16:48] = True
    pts, nrm = observed_surface([RGBDView(np.zeros((64, 64, 3), np.uint8), depth, mask, pose, k)])
    assert len(pts) > 50 and np.allclose(pts[:, 2], 0.0, atol=1e-4)
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0) and (nrm[:, 2] > 0.999).all()
    assert observed_surface([RGBDView(np.zeros((64, 64, 3), np.uint8), depth, np.zeros_like(mask), pose, k)])[0].shape == (0, 3)


def test_bad_arguments_are_clear_errors():
    with pytest.raises(ValueError, match="max_angle"):
        ContactCheckConfig(max_angle=120)
    with pytest.raises(ValueError, match="pad_z"):
        ContactCheckConfig(pad_z=(0.01, -0.04))
    with pytest.raises(ValueError, match="T \\(G, 4, 4\\)"):
        contact_angles(np.eye(4), np.array([0.08]), np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="as many normals"):
        contact_angles(_side_grasp(), np.array([0.08]), np.zeros((3, 3)), np.zeros((2, 3)))


def test_ebm_policy_option_ranks_the_grasps_past_the_cone_last():
    from activegrasp_env.point_sets import model_input_points
    from policies.grasping.ebm.model import GraspEnergyModel
    from policies.grasping.ebm.network import NetworkConfig
    from policies.grasping.centring import CentringConfig
    from policies.grasping.ebm.policy import EBMGraspPolicy, _input_surface
    from policies.grasping.ebm.sampler import SamplerConfig
    from policies.grasping.ebm import se3
    from policies.grasping.registry import make_grasp_policy

    torch.manual_seed(0)
    model = GraspEnergyModel(NetworkConfig(channels=8, hidden=32)).eval()
    rng = np.random.default_rng(0)
    box, nrm = _turned_box(30.0, half=(0.04, 0.03, 0.03), n=3000)
    tgt = box + [0.5, 0.0, 0.3]
    pts = model_input_points(tgt, rng.normal(size=(300, 3)) * 0.1 + [0.5, 0, 0.3])
    sampler = SamplerConfig(num_grasps=64, levels=3, steps_per_level=1, refine_steps=1)
    cfg = CentringConfig(demote_collisions=False)  # so that the only reordering is the cone's
    centred = EBMGraspPolicy(model, sampler, centring=cfg)
    cone = EBMGraspPolicy(model, sampler, centring=cfg, contact_check=True)

    def flags(rows, surface):
        T, w = se3.rows_to_poses(torch.as_tensor(rows, dtype=torch.float32)[None])
        return over_cone(T[0].double().numpy(), w[0].double().numpy(), surface)

    for surface in ((tgt, nrm), None):  # the views' surface, or the input points' own (from_points' default)
        r0, p0 = centred.from_points(pts, 64, seed=0)
        ref = surface if surface is not None else _input_surface(pts, ContactCheckConfig())
        bad = flags(r0, ref)
        assert 0 < bad.sum() < len(bad)
        want = np.concatenate([r0[~bad], r0[bad]])  # a stable partition of the model's ranking
        for k in (64, 16, 3):
            r1, p1 = cone.from_points(pts, k, seed=0, surface=surface)
            np.testing.assert_array_equal(r1, want[:k])
            np.testing.assert_allclose(cone.score(pts, r1), p1, rtol=1e-5)  # p_S stays the model's
    assert make_grasp_policy("ebm-cone").contact_check == ContactCheckConfig()
    assert make_grasp_policy("ebm-centred").contact_check is None
    with pytest.raises(TypeError, match="contact_check must be"):
        EBMGraspPolicy(model, sampler, contact_check="yes")
