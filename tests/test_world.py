"""The simulated world on the real simulator: camera, scenes, state, determinism, motion and grasps."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from activegrasp_env.camera import linearize_depth
from activegrasp_env.config import CameraConfig, WorldConfig
from activegrasp_env.geometry import look_at, matrix_to_quat, pose_matrix, quat_to_matrix
from activegrasp_env.scene import Scene
from activegrasp_env.types import Grasp, Outcome
from activegrasp_env.world import World


SCENES = Path(__file__).resolve().parents[1] / "assets" / "scenes" / "ycb"


def _shipped(w: World, seed: int) -> Scene:
    """Load the shipped YCB scene generated from ``seed`` (its file records the seed): for tests whose subject is not
    the generator, loading (0.15 s) instead of generating (about 2 s) the same clutter."""
    scene = Scene.load(SCENES / f"{seed:04d}.json")
    assert scene.seed == seed
    w.load_scene(scene)
    return scene

from conftest import protocol_members, top_down_grasp


# -- pure helpers -------------------------------------------------------------------------------------------
def test_quaternion_roundtrip_and_look_at_convention():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[3] >= 0 else -q
        assert np.allclose(matrix_to_quat(quat_to_matrix(q)), q, atol=1e-12)
    T = look_at([1.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    assert np.allclose(T[:3, 2], -np.array([1, 0, 1]) / np.sqrt(2))  # z forward
    assert T[2, 1] < 0  # image y (down) points down in the world
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    with pytest.raises(ValueError):
        look_at([0, 0, 0], [0, 0, 0])


def test_depth_linearisation_is_exact():
    near, far = 0.05, 2.0
    z = np.array([0.05, 0.3, 1.0, 1.99])
    b = (1 / near - 1 / z) / (1 / near - 1 / far)  # OpenGL depth buffer value of metric depth z
    assert np.allclose(linearize_depth(b, near, far), z, rtol=1e-6)
    assert np.isinf(linearize_depth(np.array([1.0]), near, far)[0])


def test_camera_config_rejects_bad_values():
    with pytest.raises(ValueError, match="at least 256"):
        CameraConfig(width=128, height=128)
    with pytest.raises(ValueError, match="renderer"):
        CameraConfig(renderer="vulkan")


# -- camera on the real renderer -------------------------------------------------------------------------------
def test_camera_projects_a_known_point_with_opencv_convention(ycb_world):
    w = ycb_world
    w.single_object_scene("tennis_ball", xy=(0.55, 0.05))
    c = w.target_position()
    eye = c + np.array([-0.25, 0.1, 0.3])
    view = w.render(look_at(eye, c))
    k = view.intrinsics
    assert view.rgb.dtype == np.uint8 and view.rgb.shape == (k.height, k.width, 3)
    assert view.depth.dtype == np.float32 and view.target_mask.dtype == bool
    v, u = np.nonzero(view.target_mask)
    # The ball's centre projects to the image centre (the camera looks at it) ...
    assert abs(u.mean() + 0.5 - k.cx) < 2.0 and abs(v.mean() + 0.5 - k.cy) < 2.0
    # ... and its visible surface is one radius (3.3 cm) nearer than its centre along the optical axis.
    z_centre = float(np.linalg.norm(c - eye))
    d_min = float(view.depth[view.target_mask].min())
    assert 0.025 < z_centre - d_min < 0.04
    # Unprojected target pixels lie on the ball.
    pts = view.points_world(view.target_mask)
    r = np.linalg.norm(pts - c, axis=1)
    assert np.median(r) == pytest.approx(0.0325, abs=0.004)
    # The table (z = 0) unprojects to z = 0 where neither the ball nor the robot is.
    table = view.points_world(~view.target_mask & np.isfinite(view.depth))
    assert np.median(np.abs(table[:, 2])) < 2e-3


def test_render_rejects_bad_poses(ycb_world):
    T = np.eye(4)
    T[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ycb_world.render(T)
    with pytest.raises(ValueError, match="4x4"):
        ycb_world.render(np.eye(3))


def test_egl_renderer_option_records_which_renderer(ycb_dir):
    w = World(WorldConfig(object_set="ycb", object_set_kwargs={"root": ycb_dir}, camera=CameraConfig(renderer="egl")))
    try:
        w.single_object_scene("foam_brick")
        c = w.target_position()
        v = w.render(look_at(c + np.array([-0.2, 0.0, 0.3]), c))
        assert v.renderer == "egl"
        assert v.target_mask.sum() > 50 and np.isfinite(v.depth).mean() > 0.5
    finally:
        w.close()


# -- scenes -------------------------------------------------------------------------------------------------
def test_scene_json_roundtrip_reproduces_the_state_bitwise(ycb_world, ycb_dir, tmp_path):
    w = ycb_world
    scene = w.reset(seed=3)
    assert len(scene.objects) == 10
    cam = look_at(np.array([0.5, -0.35, 0.45]), np.array([0.5, 0.0, 0.0]))
    v1 = w.render(cam)
    poses1 = [T for _, T in w.object_poses()]
    path = tmp_path / "scene.json"
    scene.save(path)
    assert path.stat().st_size < 5000
    w2 = World(WorldConfig(object_set="ycb", object_set_kwargs={"root": ycb_dir}))
    try:
        w2.load_scene(Scene.load(path))
        v2 = w2.render(cam)
        assert np.array_equal(v1.rgb, v2.rgb) and np.array_equal(v1.depth, v2.depth)
        assert np.array_equal(v1.target_mask, v2.target_mask)
        for a, b in zip(poses1, (T for _, T in w2.object_poses())):
            assert np.array_equal(a, b)
    finally:
        w2.close()


def test_scene_objects_are_on_the_table_in_the_region(ycb_world):
    w = ycb_world
    w.reset(seed=5)
    sc = w.config.scene
    for name, T in w.object_poses():
        x, y, z = T[:3, 3]
        assert abs(x - sc.region_center[0]) <= sc.region_size[0] / 2 + sc.keep_region_margin, name
        assert abs(y - sc.region_center[1]) <= sc.region_size[1] / 2 + sc.keep_region_margin, name
        assert z > 0.0, name


def test_settled_scene_stays_put(ycb_world):
    w = ycb_world
    w.reset(seed=7)
    before = np.array([T[:3, 3] for _, T in w.object_poses()])
    w.step(int(2.0 / w.config.time_step))
    after = np.array([T[:3, 3] for _, T in w.object_poses()])
    drift = np.linalg.norm(after - before, axis=1)
    assert drift.max() < 2e-3, f"objects drifted by up to {drift.max() * 1000:.2f} mm"


def test_scene_file_errors_are_clear(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not a valid scene JSON"):
        Scene.load(bad)
    bad.write_text(json.dumps({"format": 99}))
    with pytest.raises(ValueError, match="unsupported scene format"):
        Scene.load(bad)


def test_save_and_restore_state(ycb_world):
    w = ycb_world
    _shipped(w, 1)
    state = w.save_state()
    cam = look_at(np.array([0.5, -0.35, 0.45]), np.array([0.5, 0.0, 0.0]))
    ref = w.render(cam)
    w.step(60)
    ref_after = [T for _, T in w.object_poses()]
    g = top_down_grasp(w)
    w.execute_grasps([g])
    w.restore_state(state)
    assert np.array_equal(w.render(cam).rgb, ref.rgb)
    assert np.allclose(w.arm.q(), state.arm_q)
    w.step(60)
    for a, b in zip(ref_after, (T for _, T in w.object_poses())):
        assert np.array_equal(a, b)
    # A state saved mid-simulation (with contacts cached) continues to within 1e-5.
    mid = w.save_state()
    w.step(30)
    ref_mid = [T for _, T in w.object_poses()]
    w.execute_grasps([g])
    w.restore_state(mid)
    w.step(30)
    for a, b in zip(ref_mid, (T for _, T in w.object_poses())):
        assert np.allclose(a, b, atol=1e-5)
    _shipped(w, 2)
    with pytest.raises(ValueError, match="earlier scene"):
        w.restore_state(state)


# -- determinism ---------------------------------------------------------------------------------------------
def _episode(ycb_dir: str, gripper: str = "arm"):
    w = World(WorldConfig(object_set="ycb", gripper=gripper, object_set_kwargs={"root": ycb_dir}))
    try:
        scene = w.reset(seed=11)
        c = w.target_position()
        views = [w.render(look_at(c + np.array([-0.3, 0.0, 0.3]), c))]
        if gripper == "arm":
            rep = w.move_camera_to(look_at(c + np.array([-0.15, -0.2, 0.3]), c))
            views.append(w.capture())
            motion = (rep.ok, rep.joint_path_length, rep.sim_time)
        else:
            motion = None
        res = w.execute_grasps([top_down_grasp(w)])
        poses = [T for _, T in w.object_poses()]
        return scene, views, motion, res, poses
    finally:
        w.close()


@pytest.mark.parametrize("gripper", ["arm", "free_hand"])
def test_same_seed_same_actions_bitwise_identical(ycb_dir, gripper):
    a, b = _episode(ycb_dir, gripper), _episode(ycb_dir, gripper)
    assert a[0].to_dict() == b[0].to_dict()
    for va, vb in zip(a[1], b[1]):
        assert np.array_equal(va.rgb, vb.rgb) and np.array_equal(va.depth, vb.depth)
        assert np.array_equal(va.target_mask, vb.target_mask) and np.array_equal(va.pose, vb.pose)
    assert a[2] == b[2]
    assert a[3] == b[3]
    for pa, pb in zip(a[4], b[4]):
        assert np.array_equal(pa, pb)


def test_world_history_does_not_leak_into_the_next_scene(ycb_world, ycb_dir):
    w = ycb_world
    _shipped(w, 4)
    w.execute_grasps([top_down_grasp(w)])
    _shipped(w, 9)
    cam = look_at(np.array([0.5, -0.35, 0.45]), np.array([0.5, 0.0, 0.0]))
    fresh = World(WorldConfig(object_set="ycb", object_set_kwargs={"root": ycb_dir}))
    try:
        _shipped(fresh, 9)
        assert np.array_equal(w.render(cam).rgb, fresh.render(cam).rgb)
    finally:
        fresh.close()


# -- arm motion ------------------------------------------------------------------------------------------------
def test_move_camera_to_reachable_view(ycb_world):
    w = ycb_world
    _shipped(w, 2)
    c = w.target_position()
    goal = look_at(c + np.array([-0.2, 0.15, 0.3]), c)
    rep = w.move_camera_to(goal)
    assert rep.ok, rep.reason
    assert np.abs(w.camera_pose()[:3, 3] - goal[:3, 3]).max() < 2e-3
    assert np.abs(w.camera_pose()[:3, :3] - goal[:3, :3]).max() < 1e-2
    assert rep.joint_path_length > 0 and rep.hand_path_length > 0 and rep.sim_time > 0
    assert not rep.disturbed
    view = w.capture()
    assert view.target_mask.sum() > 0


def test_unreachable_and_colliding_views_are_refused(ycb_world):
    w = ycb_world
    _shipped(w, 2)
    q0 = w.arm.q()
    far = look_at(np.array([1.6, 0.0, 0.4]), np.array([1.0, 0.0, 0.0]))
    rep = w.move_camera_to(far)
    assert not rep.ok and "no IK" in rep.reason
    under = look_at(np.array([0.5, 0.0, 0.02]), np.array([0.5, 0.3, 0.02]))  # hand would be inside the table
    plan = w.plan_views(under[None])
    assert not plan.reachable[0]
    assert np.array_equal(w.arm.q(), q0), "a refused motion must not move the arm"


def test_path_collision_is_detected_and_refused(ycb_world):
    w = ycb_world
    w.single_object_scene("bleach_cleanser", xy=(0.45, 0.0))
    arm = w.arm
    # A configuration with the hand inside the bottle: the straight joint path to it is in collision.
    c = w.target_position()
    hand = pose_matrix(c, matrix_to_quat(np.diag([1.0, -1.0, -1.0])))
    ik = w.kin.ik(hand[None], arm.q())
    assert ik.ok[0]
    path = arm.interpolate(arm.q(), ik.q[0])
    assert arm.path_collision(path, w.obstacles)
    rep = w.move_to_configuration(ik.q[0])
    assert not rep.ok and "collides" in rep.reason
    # Forcing that motion without the checks is noticed as a disturbance of the scene.
    rep = arm.follow(path, w.step, w.config.time_step, watch=w.body_ids)
    assert rep.disturbed and not rep.ok


def test_view_plan_rejects_nan(ycb_world):
    T = np.eye(4)
    T[2, 3] = np.nan
    with pytest.raises(ValueError, match="camera pose 0"):
        ycb_world.plan_views(T[None])


# -- grasps ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("gripper", ["arm", "free_hand"])
@pytest.mark.parametrize("name,dz", [("tomato_soup_can", 0.03), ("banana", 0.012), ("foam_brick", 0.02)])
def test_scripted_top_down_grasp_succeeds(ycb_dir, gripper, name, dz):
    w = World(WorldConfig(object_set="ycb", gripper=gripper, object_set_kwargs={"root": ycb_dir}))
    try:
        w.single_object_scene(name)
        res = w.execute_grasps([top_down_grasp(w, dz)])
        assert res.outcome is Outcome.SUCCESS, (res, res.rejections)
        assert res.executed_index == 0
        assert res.lift_height >= w.config.grasp.success_lift
        assert 0.002 < res.final_width <= 0.0805
    finally:
        w.close()


@pytest.mark.parametrize("gripper", ["arm", "free_hand"])
def test_grasp_in_empty_air_is_fail(ycb_dir, gripper):
    w = World(WorldConfig(object_set="ycb", gripper=gripper, object_set_kwargs={"root": ycb_dir}))
    try:
        w.single_object_scene("tomato_soup_can", xy=(0.5, -0.2))
        g = top_down_grasp(w)
        air = Grasp(g.position + np.array([0.0, 0.3, 0.05]), g.quaternion, 0.08)
        res = w.execute_grasps([air])
        assert res.outcome is Outcome.FAIL
        assert res.executed_index == 0
    finally:
        w.close()


def test_unreachable_grasp_is_invalid_and_ranked_list_takes_first_feasible(ycb_world):
    w = ycb_world
    w.single_object_scene("tomato_soup_can")
    g = top_down_grasp(w, 0.03)
    unreachable = Grasp(np.array([0.98, 0.55, 0.5]), g.quaternion, 0.08)
    res = w.execute_grasps([unreachable])
    assert res.outcome is Outcome.INVALID and "rejected" in res.reason
    assert "IK" in res.rejections[0]
    nan_row = Grasp(np.full(3, np.nan), np.full(4, np.nan), float("nan"))
    zero_q = Grasp(g.position, np.zeros(4), 0.08)
    off_table = Grasp(np.array([0.5, 2.0, 0.1]), g.quaternion, 0.08)
    w.single_object_scene("tomato_soup_can")
    res = w.execute_grasps([zero_q, off_table, unreachable, g, nan_row])
    assert res.executed_index == 3, res.rejections
    assert "zero-norm" in res.rejections[0] and "off the table" in res.rejections[1]
    assert res.outcome is Outcome.SUCCESS
    assert w.execute_grasps([]).outcome is Outcome.INVALID
    assert w.execute_grasps(None).reason == "no grasp given"


def test_cracker_box_across_its_wide_side_is_not_success(ycb_world):
    w = ycb_world
    w.single_object_scene("cracker_box")
    res = w.execute_grasps([top_down_grasp(w, 0.03, wide=True)])
    assert res.outcome is not Outcome.SUCCESS


def test_fingers_pushed_past_their_limit_never_count(ycb_dir):
    """Force a grasp across a 10 cm can (the planner bypassed: executed as if planned): never Success."""
    from activegrasp_env.grasp_execution import GraspPlan, execute_plan, grasp_hand_poses, lift_pose

    w = World(WorldConfig(object_set="ycb", gripper="free_hand", object_set_kwargs={"root": ycb_dir}))
    try:
        w.single_object_scene("master_chef_can")
        g = top_down_grasp(w, 0.03)
        pre, goal = grasp_hand_poses(g, w.config.grasp)
        outcome, details = execute_plan(w, GraspPlan(pre, goal, lift_pose(goal, w.config.grasp), 0.08))
        assert outcome is not Outcome.SUCCESS
    finally:
        w.close()


# -- the procedural default -----------------------------------------------------------------------------------
def test_procedural_world_generates_a_settled_scene():
    w = World()  # the embedded default: procedural objects, no downloads
    try:
        scene = w.reset(seed=0)
        assert scene.object_set == "procedural" and len(scene.objects) == 10
        before = np.array([T[:3, 3] for _, T in w.object_poses()])
        w.step(240)
        after = np.array([T[:3, 3] for _, T in w.object_poses()])
        assert np.linalg.norm(after - before, axis=1).max() < 2e-3
    finally:
        w.close()


def test_two_worlds_coexist_in_one_process(ycb_dir):
    a = World(WorldConfig(object_set="ycb", object_set_kwargs={"root": ycb_dir}))
    b = World(WorldConfig(object_set="ycb", object_set_kwargs={"root": ycb_dir}))
    try:
        a.reset(seed=0)
        b.single_object_scene("banana")
        assert len(a.body_ids) == 10 and len(b.body_ids) == 1
        a.close()
        a.close()  # idempotent
        assert b.render(look_at(np.array([0.3, 0, 0.4]), np.array([0.5, 0, 0]))).target_mask.any()
    finally:
        a.close()
        b.close()


# -- the helpers' view of the world ---------------------------------------------------------------------------
@pytest.mark.parametrize("gripper", ["arm", "free_hand"])
def test_world_implements_every_helper_protocol_publicly(gripper):
    import inspect
    import typing

    from activegrasp_env import world_api

    protocols = [v for v in vars(world_api).values() if isinstance(v, type) and typing.Protocol in v.__mro__[1:]]
    assert {p.__name__ for p in protocols} >= {"ViewPlanningWorld", "GraspingWorld", "SnapshotWorld", "SceneBuildingWorld",
                                              "LabellingWorld", "RecordingWorld"}
    missing_mark = object()
    w = World(WorldConfig(gripper=gripper))
    try:
        for proto in protocols:
            members = protocol_members(proto)
            assert members and not any(n.startswith("_") for n in members), proto
            missing = [n for n in sorted(members) if inspect.getattr_static(w, n, missing_mark) is missing_mark]
            assert not missing, f"World lacks {missing} of {proto.__name__}"
            for n in members:  # methods stay methods, properties stay properties
                declared = inspect.getattr_static(proto, n, None)
                if isinstance(declared, property):
                    assert isinstance(inspect.getattr_static(type(w), n), property), (proto.__name__, n)
                elif callable(declared):
                    assert callable(getattr(w, n)), (proto.__name__, n)
        assert w.build_count == 1 and (w.arm is None) == (gripper == "free_hand")
        with pytest.raises(AttributeError):
            w.build_count = 5  # read-only: only build() bumps it
    finally:
        w.close()
