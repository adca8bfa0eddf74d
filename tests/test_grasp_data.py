"""Grasp data on the real simulator: candidates, hand-checked labels, shards, determinism, resume, the Dataset,
and the model inputs against the Gaussian map's points."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from activegrasp_env.grasp_data.candidates import CandidateConfig, antipodal_candidates, perturbed, random_near
from activegrasp_env.grasp_data.labelling import LabelConfig, Labeller
from activegrasp_env.grasp_data.scene_record import DataConfig

ROOT = Path(__file__).resolve().parents[1]
SMALL = DataConfig(candidates=CandidateConfig(antipodal=12, hard_negatives=4, easy_negatives=2), views=(1, 2), sdf_samples=64)


def _quat_rows(R: np.ndarray, centre: np.ndarray, width: float) -> np.ndarray:
    from activegrasp_env.geometry import matrix_to_quat

    return np.concatenate([centre, matrix_to_quat(R), [width]])[None]


# -- candidates ---------------------------------------------------------------------------------------------
def test_antipodal_candidates_on_a_box():
    import trimesh

    box = trimesh.creation.box(extents=(0.05, 0.12, 0.08))
    box.apply_translation([0.5, 0.0, 0.04])
    rows = antipodal_candidates(box, 64, np.random.default_rng(0))
    assert rows.shape == (64, 8) and np.all(np.isfinite(rows))
    from activegrasp_env.grasp_data.candidates import _quats_to_matrices

    R = _quats_to_matrices(rows[:, 3:7])
    y, z = R[:, :, 1], R[:, :, 2]
    assert np.allclose(np.einsum("ni,ni->n", y, z), 0.0, atol=1e-9)  # approach perpendicular to closing axis
    assert np.all(z[:, 2] <= CandidateConfig().max_approach_up + 1e-9)  # never from below the table
    # closing axes are face normals of the box (the pairs are antipodal), pairs at most 9 cm wide: x or z faces
    along = np.abs(y).max(axis=1)
    assert np.all(along > np.cos(np.radians(20.5)))
    assert np.all(np.abs(y[:, 1]) < 0.5), "12 cm wide pairs exceed max_pair_width"
    assert np.all(rows[:, 7] <= 0.08 + 1e-12)


def test_negatives_are_near_the_object():
    rng = np.random.default_rng(1)
    bounds = np.array([[0.45, -0.05, 0.0], [0.55, 0.05, 0.1]])
    easy = random_near(bounds, 50, rng)
    assert easy.shape == (50, 8)
    assert np.all(easy[:, :3] >= bounds[0] - 0.05 - 1e-9) and np.all(easy[:, :3] <= bounds[1] + 0.05 + 1e-9)
    hard = perturbed(easy[:5], 20, rng)
    assert hard.shape == (20, 8)
    assert np.allclose(np.linalg.norm(hard[:, 3:7], axis=1), 1.0)
    assert np.median(np.min(np.linalg.norm(hard[:, None, :3] - easy[None, :5, :3], axis=2), axis=1)) < 0.05


# -- hand-checked labels ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def primitive_world():
    from activegrasp_env.config import WorldConfig
    from activegrasp_env.world import World

    w = World(WorldConfig(object_set="primitives", gripper="free_hand"))
    yield w
    w.close()


def _upright(world, kind: str, pick):
    """A primitive of ``kind`` chosen by ``pick(extents)``, alone on the table; returns its true mesh."""
    from activegrasp_env.objects.meshes import body_mesh

    names = [n for n in world.objects.names() if n.startswith(f"primitives/{kind}_")]
    name = min(names, key=lambda n: pick(world.objects.spec(n).extents))
    world.single_object_scene(name)
    spec = world.objects.spec(name)
    return body_mesh(world.client, world.target_id, spec.urdf_path, spec.scale)


def test_hand_checked_labels(primitive_world):
    w = primitive_world
    # a slim cylinder standing on the table: a side grasp across its diameter at half height succeeds
    mesh = _upright(w, "cylinder", lambda e: abs(max(e[0], e[1]) - 0.05) + (0 if e[2] > 0.07 else 1))
    lo, hi = mesh.bounds
    diameter = float(max(hi[:2] - lo[:2]))
    assert diameter < 0.07 and hi[2] - lo[2] > 0.06, (diameter, hi[2] - lo[2])
    c = (lo + hi) / 2
    side = np.column_stack([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # x, y (closing), z (approach -x)
    side = np.column_stack([np.cross([0.0, 1.0, 0.0], [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    for mode in ("fast", "full"):
        lab = Labeller(w, LabelConfig(mode=mode))
        ok = lab.label(_quat_rows(side, c, min(diameter + 0.02, 0.08))[0])
        assert ok.success and ok.reason == "success", (mode, ok)
        air = lab.label(_quat_rows(side, c + np.array([0.0, 0.25, 0.05]), 0.08)[0])
        assert not air.success and air.reason == "never_touched", (mode, air)
        w.load_scene(w.scene)
    # a box wider than 8 cm across every horizontal direction: a grasp across it never succeeds
    mesh = _upright(w, "box", lambda e: -min(e[0], e[1]))
    lo, hi = mesh.bounds
    if min(hi[:2] - lo[:2]) <= 0.081:
        pytest.skip("no primitive box wider than 8 cm in the set")  # pragma: no cover
    c = (lo + hi) / 2
    top = np.column_stack([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    lab = Labeller(w, LabelConfig())
    for yaw in np.linspace(0, np.pi, 6, endpoint=False):
        Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1.0]])
        g = lab.label(_quat_rows(Rz @ top, c + np.array([0.0, 0.0, (hi[2] - lo[2]) / 2 - 0.03]), 0.08)[0])
        assert not g.success, (yaw, g)


# -- generation: both object sets, determinism, resume, Dataset -------------------------------------------------
def _generate(out, scenes, workers, object_set="training", seed=3):
    from activegrasp_env.grasp_data.generate import generate
    from dataclasses import replace

    return generate(out, scenes, seed=seed, workers=workers, cfg=replace(SMALL, object_set=object_set),
                    scenes_per_shard=1, progress=False)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """Two training scenes (one per shard), generated by one worker without interruption."""
    out = tmp_path_factory.mktemp("reference")
    return out, _generate(out, 2, 1)


@pytest.mark.slow
def test_generation_is_identical_with_1_and_2_workers(tmp_path, reference):
    ref, m1 = reference
    m2 = _generate(tmp_path / "w2", 2, 2)
    assert m1["totals"] == m2["totals"] and m1["totals"]["scenes"] == 2
    for name in m1["shards"]:
        assert (ref / name).read_bytes() == (tmp_path / "w2" / name).read_bytes(), name


@pytest.mark.slow
def test_dataset_items_and_splits_by_object(reference):
    from policies.grasping.dataset import GraspDataset

    ref, _ = reference
    ds = GraspDataset(ref, "all")
    item = ds[0]
    assert item["points"].shape == (1024, 4) and set(item["points"][:, 3].tolist()) == {0.0, 1.0}
    assert item["grasps"].shape[1] == 8 and len(item["success"]) == len(item["grasps"])
    assert item["sdf_points"].shape == (64, 3)
    sdf = item["sdf"].numpy()
    assert np.isfinite(sdf).all() and (sdf < 0).any() and (sdf > 0).any()
    # train / val by object: disjoint targets, val targets are the manifest's val objects
    val = set(ds.manifest["split"]["val_objects"])
    assert val and val < set(ds.manifest["objects"])
    assert any(n.startswith("primitives/") for n in val) and any(n.startswith("procedural/") for n in val)
    assert not any(n in val for n in GraspDataset(ref, "train").targets())
    assert all(n in val for n in GraspDataset(ref, "val").targets())
    assert len(GraspDataset(ref, "train")) + len(GraspDataset(ref, "val")) == len(ds) == 2
    with pytest.raises(ValueError, match="training dataset"):
        GraspDataset(ref, "test")


@pytest.mark.slow
def test_ycb_test_split(tmp_path, ycb_dir):
    m = _generate(tmp_path / "ycb", 1, 1, object_set="ycb")
    assert m["split"]["test"] and m["totals"]["scenes"] == 1
    from policies.grasping.dataset import GraspDataset

    ds = GraspDataset(tmp_path / "ycb", "test")
    assert len(ds) == 1 and "/" not in ds.targets()[0]  # YCB names are bare
    with pytest.raises(ValueError, match="test dataset"):
        GraspDataset(tmp_path / "ycb", "train")


@pytest.mark.slow
def test_resume_after_kill(tmp_path, reference):
    ref, _ = reference
    out = tmp_path / "killed"
    code = ("import sys; sys.path.insert(0, %r)\n"
            "from tests.test_grasp_data import SMALL\n"
            "from activegrasp_env.grasp_data.generate import generate\n"
            "generate(%r, 2, seed=3, workers=1, cfg=SMALL, scenes_per_shard=1, progress=False)\n") % (str(ROOT), str(out))
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, start_new_session=True)
    first = out / "shard_00000.npz"
    t0 = time.time()
    while not first.exists() and time.time() - t0 < 240 and proc.poll() is None:
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert first.exists(), "the first shard never appeared"
    assert not (out / "shard_00001.npz").exists(), "killed too late to test resuming"
    stamp = first.stat().st_mtime_ns
    m = _generate(out, 2, 1)
    assert m["totals"]["scenes"] == 2 and first.stat().st_mtime_ns == stamp  # the finished shard is not redone
    assert not list(out.glob("*.tmp*")), "the killed run's partial files were not cleared"
    for name in m["shards"]:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name  # nothing lost, nothing different
    from activegrasp_env.revision import code_revision

    assert m["code_revisions"] == [code_revision()]  # both sittings ran this code: listed once
    from activegrasp_env.grasp_data.generate import generate

    with pytest.raises(ValueError, match="other settings"):
        generate(out, 2, seed=4, workers=1, cfg=SMALL, scenes_per_shard=1, progress=False)


def test_protocol_views_start_with_the_benchmarks_fixed_initial_views(tmp_path):
    from dataclasses import replace

    from activegrasp_env.grasp_data.generate import generate
    from activegrasp_env.grasp_data.shards import read_shard
    from activegrasp_env.protocol import ProtocolConfig, initial_view_poses

    cfg = replace(SMALL, view_mode="protocol", views=(3, 3), distractors=(9, 9))
    m = generate(tmp_path, 1, seed=5, workers=1, cfg=cfg, scenes_per_shard=1, progress=False)
    a = read_shard(tmp_path / next(iter(m["shards"])))
    n = int(a["num_views"][0])
    assert n in (3, 4)  # 4: the target hid in all three and a view from above was added
    np.testing.assert_allclose(a["view_poses"][0][:2], initial_view_poses(ProtocolConfig()), atol=1e-6)
    assert len(json.loads(str(a["scene_json"][0]))["objects"]) == 10  # 9 distractors: the benchmark's clutter
    assert m["settings"]["data"]["view_mode"] == "protocol"


def test_view_mode_and_clutter_errors():
    with pytest.raises(ValueError, match="view_mode must be one of"):
        DataConfig(view_mode="fixed")
    with pytest.raises(ValueError, match="2 fixed initial views first"):
        DataConfig(view_mode="protocol", views=(1, 4))
    r = subprocess.run([sys.executable, "-m", "benchmarks.cli", "data", "generate", "--out", "x", "--scenes", "1",
                        "--view-mode", "protocol", "--views", "1", "4"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "views must satisfy 2 <= min" in r.stderr, r.stderr


def test_a_dataset_written_before_view_mode_resumes(tmp_path, reference):
    import shutil

    ref, m1 = reference
    out = tmp_path / "old"
    shutil.copytree(ref, out)
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["settings"]["data"]["view_mode"]  # as the manifests of data made before the field existed
    (out / "manifest.json").write_text(json.dumps(manifest))
    m = _generate(out, 2, 1)
    assert m["totals"] == m1["totals"] and m["run"]["new_grasps"] == 0


def test_code_revision_of_this_checkout_and_outside_git(tmp_path):
    from activegrasp_env.revision import code_revision

    rev = code_revision()
    if (ROOT / ".git").exists():
        head = rev.removesuffix("+modified")
        assert len(head) == 40 and all(c in "0123456789abcdef" for c in head)
    assert code_revision(tmp_path) is None  # not a git checkout


def test_cli_help_and_bad_dataset(tmp_path):
    r = subprocess.run([sys.executable, "-m", "benchmarks.cli", "data", "generate", "--help"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "--scenes" in r.stdout and "--workers" in r.stdout
    from policies.grasping.dataset import GraspDataset

    with pytest.raises(FileNotFoundError, match="activegrasp data generate"):
        GraspDataset(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"split": {"test": False, "val_objects": []}, "object_set": "training",
                                                        "shards": {"shard_00000.npz": {}}}))
    (tmp_path / "shard_00000.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable grasp-data shard"):
        GraspDataset(tmp_path)


# -- the model's inputs against the Gaussian map's points ---------------------------------------------------------
@pytest.mark.slow
def test_model_inputs_match_the_maps_points(ycb_dir):
    """Same views, two routes: unprojected pixels (the data) and the Gaussian map (test time) give target points
    as close to the true surface and covering it alike."""
    from scipy.spatial import cKDTree

    from activegrasp_env.config import WorldConfig
    from activegrasp_env.geometry import look_at
    from activegrasp_env.objects.meshes import body_mesh
    from activegrasp_env.point_sets import model_input_points
    from activegrasp_env.world import World
    from policies.perception.gaussian_map.points import grasp_points
    from policies.perception.gaussian_map.train import GaussianMapper

    world = World(WorldConfig(object_set="ycb", object_set_kwargs={"root": ycb_dir}, gripper="free_hand"))
    rows = []
    try:
        for seed in (0,):
            scene = world.reset(seed)
            o = scene.objects[scene.target]
            spec = world.object_spec(o.name, o.scale)
            mesh = body_mesh(world.client, world.target_id, spec.urdf_path, spec.scale)
            c = mesh.bounds.mean(0)
            views = [world.render(look_at(c + np.array([0.35 * np.cos(a), 0.35 * np.sin(a), 0.3]), c)) for a in (0.3, 2.4, 4.5)]
            tgt = np.concatenate([v.points_world(v.target_mask.astype(bool)) for v in views])
            bg = np.concatenate([v.points_world(~v.target_mask.astype(bool)) for v in views])
            data = model_input_points(tgt, bg)
            mapper = GaussianMapper()
            for v in views:
                mapper.add_view(v)
            gp = grasp_points(mapper.map)
            surface = mesh.sample(4000, seed=0) if hasattr(mesh, "sample") else None
            tree = cKDTree(surface)
            for what, fg in (("data", data[:512, :3]), ("map", gp.foreground.detach().numpy())):
                d = tree.query(fg)[0]
                seen = np.asarray(cKDTree(fg).query(surface)[0] < 0.01)
                rows.append((seed, o.name, what, float(np.median(d)), float(seen.mean())))
    finally:
        world.close()
    for r in rows:
        print("seed %d %-20s %-4s median distance to surface %.4f m, surface coverage %.3f" % r)
    for i in range(0, len(rows), 2):
        data, gmap = rows[i], rows[i + 1]
        assert data[3] < 0.004 and gmap[3] < 0.01, (data, gmap)
        assert abs(data[4] - gmap[4]) < 0.25, (data, gmap)


# -- on-policy hard negatives (activegrasp data mine) ---------------------------------------------------------------
@pytest.mark.slow
def test_mining_adds_the_policys_labelled_grasps_and_resumes(tmp_path, reference):
    """A round over the 2-scene reference: every scene keeps its own rows bit for bit and gains the policy's first
    rows with source on_policy and a label; the Dataset reads it; a rerun skips finished shards and a rerun with
    other settings is refused."""
    from activegrasp_env.grasp_data.mining import MINED_SOURCE
    from activegrasp_env.grasp_data.scene_record import SOURCES
    from activegrasp_env.grasp_data.shards import read_shard
    from benchmarks.mine_grasps import main as mine_main
    from policies.grasping.dataset import GraspDataset

    ref, m_ref = reference
    out = tmp_path / "r1"
    args = ["--data", str(ref), "--out", str(out), "--policy", "antipodal", "--per-scene", "3", "--no-progress"]
    assert mine_main(args) == 0
    m = json.loads((out / "manifest.json").read_text())
    assert m["mining"][-1]["policy"] == "antipodal" and m["mining"][-1]["per_scene"] == 3
    assert m["sources"][SOURCES.index(MINED_SOURCE)] == MINED_SOURCE and m["totals"]["scenes"] == 2
    code = SOURCES.index(MINED_SOURCE)
    mined = 0
    for name in m_ref["shards"]:
        a, b = read_shard(ref / name), read_shard(out / name)
        for key in ("scene_index", "scene_json", "points", "view_poses", "sdf"):
            assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key
        for i in range(len(a["scene_index"])):
            own = slice(int(a["grasp_offsets"][i]), int(a["grasp_offsets"][i + 1]))
            lo, hi = int(b["grasp_offsets"][i]), int(b["grasp_offsets"][i + 1])
            n_own = own.stop - own.start
            assert np.array_equal(b["grasps"][lo:lo + n_own], a["grasps"][own])
            assert np.array_equal(b["success"][lo:lo + n_own], a["success"][own])
            new = slice(lo + n_own, hi)
            assert 0 < hi - lo - n_own <= 3 and (b["source"][new] == code).all()
            assert (b["success"][new] == (b["outcome"][new] == 0)).all()
            mined += hi - lo - n_own
    assert m["totals"]["mined"] == mined
    ds = GraspDataset(out, "all")
    assert len(ds) == 2 and sum(int((ds[i]["source"] == code).sum()) for i in range(2)) == mined
    before = (out / sorted(m_ref["shards"])[0]).stat().st_mtime_ns
    assert mine_main(args) == 0  # resume: nothing left to do
    assert (out / sorted(m_ref["shards"])[0]).stat().st_mtime_ns == before
    assert mine_main([*args[:-2], "4", "--no-progress"]) == 2  # other settings: refused
    assert mine_main(["--data", str(ref), "--out", str(ref), "--no-progress"]) == 2  # never into the input


@pytest.mark.slow
def test_a_round_over_the_first_scenes_copies_the_other_shards(tmp_path, reference):
    """--scenes 1: the shard of scene 0 is mined, scene 1's shard is the input's byte for byte; the manifest says so."""
    from benchmarks.mine_grasps import main as mine_main

    ref, m_ref = reference
    out = tmp_path / "part"
    args = ["--data", str(ref), "--out", str(out), "--policy", "antipodal", "--per-scene", "2", "--scenes", "1",
            "--no-progress"]
    assert mine_main(args) == 0
    m = json.loads((out / "manifest.json").read_text())
    first, second = sorted(m_ref["shards"])
    assert (out / second).read_bytes() == (ref / second).read_bytes()
    assert m["shards"][second]["mined"] == 0 < m["shards"][first]["mined"] == m["totals"]["mined"]
    assert m["mining"][-1]["scenes"] == 1 and m["totals"]["scenes"] == 2
    assert m["totals"]["grasps"] == m_ref["totals"]["grasps"] + m["totals"]["mined"]
    from activegrasp_env.grasp_data.generate import info

    said = info(out)  # the mined rows' outcomes, by split of the target object
    assert f"objects: {m['totals']['mined']}: success" in said and "on-policy" not in info(ref)
    assert mine_main(args) == 0  # resume: nothing to do
    assert mine_main([*args[:-2], "2", "--no-progress"]) == 2  # another --scenes: other settings, refused
    assert mine_main([*args[:-2], "0", "--no-progress"]) == 2  # not a count
