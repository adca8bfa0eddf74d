"""Honest outcomes: grasp paths planned whole before moving, deviations are Invalid, the camera has a body,
the camera roll is free, the world's time step reaches every motion (all on the real simulator)."""
from __future__ import annotations

import numpy as np
import psutil
import pybullet as p
import pytest

from activegrasp_env.config import CameraConfig, WorldConfig
from activegrasp_env.geometry import look_at, matrix_to_quat
from activegrasp_env.grasp_execution import GraspPlan, execute_plan, flipped, plan_grasp
from activegrasp_env.scene import Scene
from activegrasp_env.types import Grasp, Outcome
from activegrasp_env.view_planning import roll_order, rolled
from activegrasp_env.world import World

from conftest import top_down_grasp

SIDE_GRASP = np.array([0.5, 0, 0.052, 0, 0.70710678, 0, 0.70710678, 0.08])
"""The issue's reproduction: a side grasp of the tomato soup can at mid-height, from the robot's side."""


def _world(ycb_dir, gripper="arm", **kw) -> World:
    return World(WorldConfig(object_set="ycb", gripper=gripper, object_set_kwargs={"root": ycb_dir}, **kw))


def side_grasps(centre: np.ndarray, n: int = 24) -> list[Grasp]:
    """n grasps of an upright can around its axis: horizontal ones and ones tilted 25 degrees down, camera on top."""
    out = []
    for i in range(n):
        yaw, tilt = 2 * np.pi * i / n, (0.0 if i % 2 == 0 else np.radians(25))
        a = np.array([np.cos(yaw) * np.cos(tilt), np.sin(yaw) * np.cos(tilt), -np.sin(tilt)])  # approach
        x = np.cross(a, np.cross([0.0, 0.0, 1.0], a))
        x /= np.linalg.norm(x)
        R = np.stack([x, np.cross(a, x), a], axis=1)
        out.append(Grasp(centre + np.array([0.0, 0.0, 0.02 if tilt else 0.0]), matrix_to_quat(R), 0.08))
    return out


# -- planning before moving ---------------------------------------------------------------------------------
def test_reproduction_side_grasp_is_success_or_invalid_never_drop_or_fail(ycb_world):
    w = ycb_world
    w.single_object_scene("tomato_soup_can")
    q0 = w.arm.q()
    res = w.execute_grasps(SIDE_GRASP)
    assert res.outcome in (Outcome.SUCCESS, Outcome.INVALID), (res.outcome, res.reason, res.rejections)
    assert res.reason
    if res.outcome is Outcome.INVALID:
        assert res.rejections and res.rejections[0], "an infeasible row is rejected with a reason"
        assert np.array_equal(w.arm.q(), q0), "a row rejected by the planner must not move the arm"


@pytest.mark.slow
def test_sweep_of_can_grasps_arm_gives_success_or_invalid_where_the_hand_succeeds(ycb_dir):
    outcomes = {}
    for gripper in ("free_hand", "arm"):
        w = _world(ycb_dir, gripper)
        try:
            w.single_object_scene("tomato_soup_can")
            grasps = side_grasps(w.target_position())
            rows = []
            for g in grasps:
                w.single_object_scene("tomato_soup_can")
                res = w.execute_grasps([g])
                assert res.reason, res
                rows.append(res.outcome)
            outcomes[gripper] = rows
        finally:
            w.close()
    hand, arm = outcomes["free_hand"], outcomes["arm"]
    assert hand.count(Outcome.SUCCESS) >= 12, hand
    for i, (h, a) in enumerate(zip(hand, arm)):
        if h is Outcome.SUCCESS:
            assert a in (Outcome.SUCCESS, Outcome.INVALID), (i, a)
    assert arm.count(Outcome.SUCCESS) >= 6, arm


@pytest.mark.parametrize("gripper", ["arm", "free_hand"])
def test_grasp_beside_an_object_is_still_fail(ycb_dir, gripper):
    w = _world(ycb_dir, gripper)
    try:
        w.single_object_scene("tomato_soup_can")
        g = top_down_grasp(w, 0.03)
        beside = Grasp(g.position + np.array([0.0, 0.0, 0.0]) + 0.10 * _closing_axis(g), g.quaternion, 0.04)
        res = w.execute_grasps([beside])
        assert res.outcome is Outcome.FAIL, (res.outcome, res.reason, res.rejections)
        assert res.reason == "the gripper never touched the target"
    finally:
        w.close()


def _closing_axis(g: Grasp) -> np.ndarray:
    from activegrasp_env.geometry import quat_to_matrix

    return quat_to_matrix(g.quaternion)[:, 1]


@pytest.mark.parametrize("gripper", ["arm", "free_hand"])
def test_execution_that_deviates_from_its_plan_is_invalid(ycb_dir, gripper):
    """A fixed plate dropped into the planned approach after planning blocks the hand: Invalid, never Fail/Drop."""
    w = _world(ycb_dir, gripper)
    try:
        w.single_object_scene("tomato_soup_can")
        plan = plan_grasp(w, top_down_grasp(w, 0.03))
        assert isinstance(plan, GraspPlan), plan
        top = p.getAABB(w.target_id, physicsClientId=w.client)[1][2]
        c = w.target_position()
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.06, 0.06, 0.005], physicsClientId=w.client)
        p.createMultiBody(0, col, -1, [c[0], c[1], top + 0.04], physicsClientId=w.client)
        outcome, details = execute_plan(w, plan)
        assert outcome is Outcome.INVALID, (outcome, details)
        assert "deviated from the plan" in details["note"]
    finally:
        w.close()


def test_every_outcome_carries_a_reason(ycb_world):
    w = ycb_world
    w.single_object_scene("tomato_soup_can")
    success = w.execute_grasps([top_down_grasp(w, 0.03)])
    assert success.outcome is Outcome.SUCCESS and success.reason.startswith("lifted")
    w.single_object_scene("tomato_soup_can")
    g = top_down_grasp(w, 0.03)
    air = w.execute_grasps([Grasp(g.position + np.array([0.0, 0.3, 0.05]), g.quaternion, 0.08)])
    assert air.outcome is Outcome.FAIL and "never touched" in air.reason


def test_flipped_grasp_is_the_same_grasp_turned_about_the_approach_axis():
    from activegrasp_env.geometry import quat_to_matrix

    g = Grasp(np.zeros(3), np.array([0.0, 0.70710678, 0.0, 0.70710678]), 0.05)
    f = flipped(g)
    R, Rf = quat_to_matrix(g.quaternion), quat_to_matrix(f.quaternion)
    assert np.allclose(Rf[:, 2], R[:, 2]) and np.allclose(Rf[:, 1], -R[:, 1]) and np.allclose(Rf[:, 0], -R[:, 0])
    assert np.array_equal(f.position, g.position) and f.width == g.width


# -- the world's time step -----------------------------------------------------------------------------------
def test_non_default_time_step_reaches_every_arm_motion(ycb_dir):
    """At 1/480 s a grasp takes as much simulated time as at 1/240 s (the step is passed to every motion)."""
    times = {}
    for dt in (1 / 240, 1 / 480):
        w = _world(ycb_dir, time_step=dt)
        try:
            w.single_object_scene("tomato_soup_can")
            res = w.execute_grasps([top_down_grasp(w, 0.03)])
            assert res.outcome is Outcome.SUCCESS, (dt, res.reason, res.rejections)
            times[dt] = res.sim_time
        finally:
            w.close()
    assert abs(times[1 / 480] - times[1 / 240]) < 0.05 * times[1 / 240], times


# -- the camera's body ----------------------------------------------------------------------------------------
def test_camera_housing_refuses_views_inside_an_object_or_the_table(ycb_world):
    w = ycb_world
    w.single_object_scene("tomato_soup_can")
    c = w.target_position()
    top = p.getAABB(w.target_id, physicsClientId=w.client)[1][2]
    # Looking down with the lens 1.3 cm inside the can's top (the hand itself is clear of the can).
    in_can = look_at(np.array([c[0] - 0.02, c[1], top - 0.013]), np.array([c[0] - 0.02, c[1], 0.0]), up=(1.0, 0.0, 0.0))
    # Looking along +x, 5 mm above the table, turned so the hand is above the camera: only the housing is low.
    in_table = np.eye(4)
    in_table[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    in_table[:3, 3] = [0.35, 0.3, 0.005]
    for pose in (in_can, in_table):
        fixed = w.plan_views(pose[None], free_roll=False)
        assert not fixed.reachable[0] and "camera housing" in fixed.reasons[0], fixed.reasons
        assert not w.plan_views(pose[None]).reachable[0]
        rep = w.move_camera_to(pose)
        assert not rep.ok and "not reachable" in rep.reason


def test_camera_housing_sits_behind_the_lens_on_the_hand(ycb_world):
    """The housing moves with the hand, its front face centred on the lens (so the camera never sees it)."""
    w = ycb_world
    w.single_object_scene("foam_brick")
    c = w.target_position()
    assert w.move_camera_to(look_at(c + np.array([-0.15, 0.1, 0.3]), c)).ok
    T = w.camera_pose()
    st = p.getLinkState(w.arm.body, w.arm.camera_link, computeForwardKinematics=True, physicsClientId=w.client)
    depth = w.config.camera.body_size[2]
    assert np.allclose(st[0], T[:3, 3] - 0.5 * depth * T[:3, 2], atol=1e-4)  # the box centre (inertial frame)
    lo, hi = p.getAABB(w.arm.body, w.arm.camera_link, physicsClientId=w.client)
    assert np.all(T[:3, 3] >= np.array(lo) - 1e-3) and np.all(T[:3, 3] <= np.array(hi) + 1e-3)


# -- free camera roll -------------------------------------------------------------------------------------------
def test_roll_order_and_rolled_pose():
    r = roll_order(8)
    assert r[0] == 0.0 and len(r) == 8 and len(set(np.round(r, 9))) == 8
    assert np.all(np.diff(np.abs(r)) >= -1e-12)
    T = look_at(np.array([0.3, 0.2, 0.4]), np.array([0.5, 0.0, 0.0]))
    Tr = rolled(T, 0.7)
    assert np.allclose(Tr[:3, 2], T[:3, 2]) and np.allclose(Tr[:3, 3], T[:3, 3])
    assert np.isclose(np.arccos(np.clip(Tr[:3, 0] @ T[:3, 0], -1, 1)), 0.7)


def test_free_roll_reaches_more_candidates_and_reports_the_roll_used(ycb_world):
    import activegrasp_env
    from activegrasp_env.protocol import ProtocolConfig, candidate_view_poses

    w = ycb_world
    scene = Scene.load(activegrasp_env.__path__[0] + "/../assets/scenes/ycb/0000.json")
    w.load_scene(scene)
    cands = candidate_view_poses(w.target_position(), ProtocolConfig(), np.random.default_rng(0))
    fixed = w.plan_views(cands, free_roll=False)
    free = w.plan_views(cands)
    assert free.reachable.sum() > fixed.reachable.sum()
    assert np.all(free.reachable[fixed.reachable]), "a pose reachable as given stays reachable"
    assert np.all(free.roll[fixed.reachable] == 0.0)
    gained = np.nonzero(free.reachable & ~fixed.reachable)[0]
    assert np.all(free.roll[gained] != 0.0)
    # The reported pose is the requested one turned about its optical axis, and the arm reaches it.
    assert np.allclose(free.poses[:, :3, 2], cands[:, :3, 2]) and np.allclose(free.poses[:, :3, 3], cands[:, :3, 3])
    i = int(gained[0])
    assert w.move_to_configuration(free.q[i]).ok
    assert np.abs(w.camera_pose()[:3, 3] - free.poses[i][:3, 3]).max() < 3e-3
    assert np.abs(w.camera_pose()[:3, :3] - free.poses[i][:3, :3]).max() < 2e-2


# -- the EGL plugin -------------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_120_resets_with_egl_keep_memory_flat():
    import activegrasp_env

    w = World(WorldConfig(camera=CameraConfig(renderer="egl")))
    try:
        scene = Scene.load(activegrasp_env.__path__[0] + "/../assets/scenes/procedural/0000.json")
        proc = psutil.Process()
        rss = []
        for i in range(120):
            w.load_scene(scene)
            if i % 10 == 0:
                w.capture()
            rss.append(proc.memory_info().rss)
        # 100 resets after the first 20 (allocator warm-up): the bound is 0.6 MB a reset, as 100 MB over 180 was
        growth = (max(rss[60:]) - rss[20]) / 2**20
        assert growth < 60, f"RSS grew {growth:.0f} MB over 100 resets"
        assert w.capture().renderer == "egl"
    finally:
        w.close()


def test_nearest_roll_shortens_the_motion_to_a_view(ycb_world):
    """The protocol's second initial view: as given it needs a 10 rad joint path; a free roll needs far less."""
    import activegrasp_env
    from activegrasp_env.protocol import ProtocolConfig, initial_view_poses

    w = ycb_world
    first, second = initial_view_poses(ProtocolConfig())
    lengths = {}
    for nearest in (False, True):
        w.load_scene(Scene.load(activegrasp_env.__path__[0] + "/../assets/scenes/ycb/0000.json"))
        assert w.move_camera_to(first).ok
        rep = w.move_camera_to(second, nearest_roll=nearest)
        assert rep.ok, rep.reason
        assert np.allclose(w.camera_pose()[:3, 2], second[:3, 2], atol=2e-2)  # same optical axis and place
        assert np.abs(w.camera_pose()[:3, 3] - second[:3, 3]).max() < 3e-3
        lengths[nearest] = rep.joint_path_length
    assert lengths[True] < 0.5 * lengths[False], lengths
