"""The grasp energy model's maths, checked rather than trusted: SE(3) maps, equivariance, the AP loss, DSM
gradients against finite differences, Langevin on a known energy, the temperature, checkpoints."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from policies.grasping.ebm import se3
from policies.grasping.ebm.checkpoint import load_checkpoint, save_checkpoint
from policies.grasping.ebm.losses import binned_ap, dsm_loss, exact_ap, perturb, sigma_of
from policies.grasping.ebm.model import GraspEnergyModel, twist_gradient
from policies.grasping.ebm.network import NetworkConfig
from policies.grasping.ebm.sampler import SamplerConfig, initial_grasps, langevin

D = torch.float64
SMALL_NET = NetworkConfig(channels=8, knn=8, hidden=32, noise_features=8)


def _random_twists(n, max_angle=3.0, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 6, generator=g, dtype=D)
    axis = x[:, 3:] / x[:, 3:].norm(dim=1, keepdim=True)
    x[:, 3:] = axis * torch.rand(n, 1, generator=g, dtype=D) * max_angle
    return x


def test_se3_maps_round_trip():
    x = _random_twists(500)
    assert torch.allclose(se3.log(se3.exp(x)), x, atol=1e-9)
    tiny = x * 1e-6
    assert torch.allclose(se3.log(se3.exp(tiny)), tiny, atol=1e-12)
    R = se3.exp(x)[:, :3, :3]
    assert torch.allclose(R @ R.transpose(1, 2), torch.eye(3, dtype=D).expand(500, 3, 3), atol=1e-12)
    assert torch.allclose(se3.quat_to_matrix(se3.matrix_to_quat(R)), R, atol=1e-12)
    rows = torch.cat([x[:, :3], se3.matrix_to_quat(R), torch.full((500, 1), 0.05, dtype=D)], 1)
    T, w = se3.rows_to_poses(rows)
    assert torch.allclose(se3.poses_to_rows(T, w), rows, atol=1e-12)


def _scene(B=2, N=256, seed=0):
    g = torch.Generator().manual_seed(seed)
    pts = torch.randn(B, N, 4, generator=g, dtype=D) * 0.05
    pts[..., 3] = (torch.arange(N) < N // 2).to(D)
    return pts


def test_logits_and_sdf_are_invariant_to_rigid_motions():
    torch.manual_seed(0)
    model = GraspEnergyModel(SMALL_NET).double()
    pts = _scene()
    T = se3.exp(_random_twists(2 * 16, seed=1).view(2, 16, 6) * torch.tensor([0.05] * 3 + [1.0] * 3, dtype=D))
    w = torch.full((2, 16), 0.05, dtype=D)
    M = se3.exp(torch.tensor([0.3, -0.2, 0.1, 0.4, -1.1, 2.0], dtype=D))
    pts2 = pts.clone()
    pts2[..., :3] = pts[..., :3] @ M[:3, :3].T + M[:3, 3]
    s1, s2 = model.encode(pts), model.encode(pts2)
    a1 = model.net.logits(s1, T, w, 0.1)
    a2 = model.net.logits(s2, M @ T, w, 0.1)
    assert a1.abs().mean() > 1e-3
    assert torch.allclose(a1, a2, atol=1e-10)
    q = torch.randn(2, 32, 3, dtype=D) * 0.05
    assert torch.allclose(model.net.sdf(s1, q), model.net.sdf(s2, q @ M[:3, :3].T + M[:3, 3]), atol=1e-10)
    # the encoder's vector features rotate with the scene (equivariance), its frame too
    f1, Z1 = model.net.encoder(s1["x"], s1["label"])
    f2, Z2 = model.net.encoder(s2["x"], s2["label"])
    assert torch.allclose(f1 @ M[:3, :3].T, f2, atol=1e-10) and torch.allclose(Z1 @ M[:3, :3].T, Z2, atol=1e-10)


def test_binned_ap_is_exact_in_the_sharp_bin_limit():
    g = torch.Generator().manual_seed(0)
    bins = 101
    idx = torch.randperm(bins, generator=g)[:40]
    scores = idx.to(D) / (bins - 1)  # every score on its own bin centre
    labels = torch.rand(40, generator=g) < 0.4
    assert abs(float(binned_ap(scores, labels, bins)) - exact_ap(scores, labels)) < 1e-12
    # coarse bins smooth it; perfect ranking gives 1 at any resolution
    perfect = torch.where(labels, 0.9, 0.1).to(D)
    assert abs(float(binned_ap(perfect, labels, 20)) - 1.0) < 1e-12
    s = scores.clone().requires_grad_(True)
    binned_ap(s, labels, 20).backward()
    assert s.grad.abs().sum() > 0


def test_noise_schedule():
    k = torch.tensor([0.01, 0.5, 1.0], dtype=D)
    s = sigma_of(k)
    assert torch.allclose(s ** 2, (0.5 ** (2 * k) - 1) / (2 * np.log(0.5)))
    assert torch.all(s[1:] > s[:-1]) and abs(float(s[-1]) - np.sqrt(0.375 / np.log(2))) < 1e-12


class ToyEnergy(torch.nn.Module):
    """E(g) = |log(m^-1 g)|^2_W / 2 for a learnable mode m = exp(theta) (an exact score is known)."""

    def __init__(self):
        super().__init__()
        self.theta = torch.nn.Parameter(torch.tensor([0.02, -0.01, 0.03, 0.2, -0.1, 0.3], dtype=D))
        self.weights = torch.tensor([400.0, 400.0, 400.0, 4.0, 4.0, 4.0], dtype=D)

    def energy(self, T):
        m = se3.exp(self.theta)
        return 0.5 * (self.weights * se3.log(torch.linalg.inv(m) @ T) ** 2).sum(-1)


def test_dsm_gradient_matches_finite_differences():
    toy = ToyEnergy()
    gen = torch.Generator().manual_seed(0)
    T0 = se3.exp(_random_twists(64, max_angle=0.5, seed=3) * torch.tensor([0.05] * 3 + [1.0] * 3, dtype=D))
    sig = sigma_of(torch.rand(64, generator=gen, dtype=D) * 0.9 + 0.05)
    Tt, eps = perturb(T0, sig, 0.1, gen)

    def loss():
        _, g = twist_gradient(toy.energy, Tt, 0.1, create_graph=True)
        return dsm_loss(g, eps, sig)

    L = loss()
    (grad,) = torch.autograd.grad(L, toy.theta)
    h = 1e-6
    fd = torch.zeros(6, dtype=D)
    for i in range(6):
        with torch.no_grad():
            toy.theta[i] += h
        up = float(loss().detach())
        with torch.no_grad():
            toy.theta[i] -= 2 * h
        dn = float(loss().detach())
        with torch.no_grad():
            toy.theta[i] += h
        fd[i] = (up - dn) / (2 * h)
    assert torch.allclose(grad, fd, rtol=1e-5, atol=1e-7), (grad, fd)


class TwoModes(torch.nn.Module):
    """Two Gaussian wells on SE(3) (std ``s`` in the sampler's scaled twist coordinates: 1 cm, 0.1 rad), each
    smoothed by the noise level as a trained model's energy is: E_sigma = -log sum_i exp(-|u_i|^2 / 2(s^2 + sigma^2))."""

    def __init__(self, modes, s=0.1):
        super().__init__()
        self.modes, self.s = modes, s
        self.scale = torch.tensor([0.1] * 3 + [1.0] * 3, dtype=D)

    def energy_and_grad(self, scene, T, width, sigma, which=0, translation_scale=0.1, create_graph=False):
        def E(Tp):
            u = torch.stack([se3.log(torch.linalg.inv(m) @ Tp) / self.scale for m in self.modes], -1)  # (..., 6, 2)
            return -torch.logsumexp(-(u ** 2).sum(-2) / (2 * (self.s ** 2 + sigma ** 2)), -1)
        return twist_gradient(E, T, translation_scale, create_graph)


def test_langevin_concentrates_on_the_modes():
    modes = [se3.exp(torch.tensor([0.5, 0.0, 0.05, 0.0, 2.0, 0.0], dtype=D)),
             se3.exp(torch.tensor([0.5, 0.08, 0.05, 1.5, 0.0, 0.0], dtype=D))]
    gen = torch.Generator().manual_seed(0)
    # start spread widely around the two modes' midpoint region: 5 cm, and any orientation
    start = se3.exp(torch.tensor([0.5, 0.04, 0.05, 0.0, 0.0, 0.0], dtype=D)).expand(1, 256, 4, 4)
    start = start @ se3.exp(torch.randn(1, 256, 6, generator=gen, dtype=D) * torch.tensor([0.05] * 3 + [1.5] * 3, dtype=D))
    T = langevin(TwoModes(modes), {}, start.contiguous(), SamplerConfig(), gen)
    u = torch.stack([se3.log(torch.linalg.inv(m) @ T[0]) for m in modes], 0)  # (2, G, 6)
    near = (u[..., :3].norm(dim=-1) < 0.01) & (u[..., 3:].norm(dim=-1) < 0.1)  # one std of the wells
    # The chains are chaotic: the bits (and so these counts) differ between CPUs. Measured over 160 runs (seeds
    # 0-79, with torch's AVX-512 and with its scalar kernels): the fraction near a mode is 0.927 +- 0.017 (min
    # 0.879), the first mode holds 32.8 +- 5.0 chains (min 21), the second 204 +- 6.5. The bounds sit 7.5 and
    # 5 standard deviations below those means; a sampler that does not move the chains scores ~0 on both.
    assert near.any(0).float().mean() > 0.8, near.sum(1)
    assert near[0].sum() >= 8 and near[1].sum() >= 8, near.sum(1)  # both modes populated


def test_temperature_is_trained_and_can_be_frozen():
    from policies.grasping.ebm.training import TrainConfig, losses

    torch.manual_seed(0)
    for learn in (True, False):
        model = GraspEnergyModel(SMALL_NET, learn_temperature=learn)
        assert any(p is model.log_temperature for p in model.parameters())
        opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-2)
        pts = _scene(2, 128).float()
        rows = torch.cat([torch.randn(2, 8, 3) * 0.03, torch.randn(2, 8, 4), torch.full((2, 8, 1), 0.06)], -1)
        batch = {"points": pts, "pos": rows, "neg": rows.flip(1) + 0.01, "pos_mask": torch.ones(2, 8, dtype=torch.bool),
                 "neg_mask": torch.ones(2, 8, dtype=torch.bool), "sdf_points": torch.randn(2, 16, 3) * 0.05,
                 "sdf": torch.randn(2, 16) * 0.01}
        before = float(model.log_temperature.detach())
        for _ in range(3):
            terms = losses(model, batch, TrainConfig(network=SMALL_NET, grasps_per_scene=8), torch.Generator().manual_seed(1))
            opt.zero_grad()
            terms["total"].backward()
            opt.step()
        if learn:
            assert model.log_temperature.grad is not None and float(model.log_temperature.grad) != 0.0
            assert float(model.log_temperature.detach()) != before
        else:
            assert float(model.log_temperature.detach()) == before == 0.0


def test_checkpoint_round_trip_and_bad_files(tmp_path):
    torch.manual_seed(0)
    model = GraspEnergyModel(SMALL_NET)
    from dataclasses import asdict

    save_checkpoint(tmp_path / "m.pt", model, asdict(SMALL_NET), 7)
    other = GraspEnergyModel(SMALL_NET)
    state = load_checkpoint(tmp_path / "m.pt", other, expect_config=asdict(SMALL_NET))
    assert state["step"] == 7
    for a, b in zip(model.state_dict().values(), other.state_dict().values()):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match="made for network"):
        load_checkpoint(tmp_path / "m.pt", GraspEnergyModel(NetworkConfig()), expect_config=asdict(NetworkConfig()))
    (tmp_path / "bad.pt").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="bad.pt: not a checkpoint file"):
        load_checkpoint(tmp_path / "bad.pt", other)
    torch.save({"weights": 1}, tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="expected an ActiveGrasp EBM checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt", other)


def test_ebm_policy_ranks_by_success_probability():
    from activegrasp_env.point_sets import model_input_points
    from policies.grasping.ebm.policy import EBMGraspPolicy

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    tgt = rng.normal(size=(300, 3)) * 0.02 + [0.5, 0.0, 0.05]
    bg = np.c_[rng.uniform(0.35, 0.65, size=(600, 2)), np.zeros(600)]
    pts = model_input_points(tgt, bg)
    policy = EBMGraspPolicy(GraspEnergyModel(SMALL_NET).eval(), SamplerConfig(num_grasps=32, levels=3, steps_per_level=1, refine_steps=1))
    rows, p = policy.from_points(pts, 8, seed=0)
    assert rows.shape == (8, 8) and p.shape == (8,)
    assert np.all(np.isfinite(rows)) and np.all(np.diff(p) <= 1e-12)  # best first
    assert np.allclose(np.linalg.norm(rows[:, 3:7], axis=1), 1.0, atol=1e-5)
    assert np.allclose(policy.score(pts, rows), p, atol=1e-5)  # the rank score is the model's p_S
    again, p2 = policy.from_points(pts, 8, seed=0)
    assert np.array_equal(rows, again) and np.array_equal(p, p2)  # seeded
    empty, pe = policy.predict([], 8)
    assert np.isnan(empty).all() and np.isnan(pe).all()


def test_geometric_policy_has_no_probability():
    from policies.grasping.antipodal import AntipodalGraspPolicy

    rows, p = AntipodalGraspPolicy().predict([], 4)
    assert rows.shape == (4, 8) and p.shape == (4,) and np.isnan(p).all()


def _tiny_dataset(root):
    """Two synthetic scenes written in the real shard format (the training loop's input)."""
    import json

    from activegrasp_env.grasp_data.scene_record import MAX_VIEWS, SceneRecord
    from activegrasp_env.grasp_data.shards import pack, write_shard

    rng = np.random.default_rng(0)
    recs = []
    for i in range(2):
        pts = np.zeros((1024, 4), np.float32)
        pts[:, :3] = rng.normal(size=(1024, 3)) * 0.03 + [0.5, 0.0, 0.05]
        pts[:512, 3] = 1.0
        g = np.zeros((12, 8), np.float32)
        g[:, :3] = rng.normal(size=(12, 3)) * 0.02 + [0.5, 0.0, 0.05]
        g[:, 3:7] = rng.normal(size=(12, 4))
        g[:, 3:7] /= np.linalg.norm(g[:, 3:7], axis=1, keepdims=True)
        g[:, 7] = 0.06
        recs.append(SceneRecord(i, "{}", "procedural/000", pts, np.full((MAX_VIEWS, 4, 4), np.nan, np.float32), 1, g,
                                np.arange(12) % 3 == 0, np.zeros(12, np.int8), np.zeros(12, np.int8), np.zeros(12, np.int8),
                                rng.normal(size=(64, 3)).astype(np.float32) * 0.03, rng.normal(size=64).astype(np.float32) * 0.01))
    write_shard(root / "shard_00000.npz", pack(recs, 0))
    (root / "manifest.json").write_text(json.dumps({"split": {"test": False, "val_objects": []}, "object_set": "training",
                                                     "shards": {"shard_00000.npz": {}}}))
    return root


def test_training_resumes_exactly(tmp_path):
    from policies.grasping.ebm.training import TrainConfig, train

    data = _tiny_dataset(tmp_path)
    cfg = TrainConfig(network=SMALL_NET, scenes_per_step=2, grasps_per_scene=4, sdf_points=16, checkpoint_every=1, log_every=1)
    straight = train(data, tmp_path / "straight", cfg, steps=3, progress=False)
    train(data, tmp_path / "resumed", cfg, steps=2, progress=False)
    resumed = train(data, tmp_path / "resumed", cfg, steps=3, progress=False)  # picks up at step 2
    a, b = (torch.load(p, weights_only=True) for p in (straight, resumed))
    assert a["step"] == b["step"] == 3
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    rows = (tmp_path / "resumed" / "log.csv").read_text().strip().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["1", "2", "3"]


def test_export_writes_a_loadable_model_without_optimiser_state(tmp_path):
    from policies.grasping.ebm.export import export, run_wall_seconds
    from policies.grasping.ebm.policy import load_model
    from policies.grasping.ebm.training import TrainConfig, train

    data = _tiny_dataset(tmp_path)
    cfg = TrainConfig(network=SMALL_NET, scenes_per_step=2, grasps_per_scene=4, sdf_points=16, checkpoint_every=1, log_every=1)
    train(data, tmp_path / "run", cfg, steps=2, progress=False)
    train(data, tmp_path / "run", cfg, steps=3, progress=False)  # a resumed run: log.csv's seconds restart
    first = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)
    wall = first["train_wall_s"]
    assert wall > 0  # the trainer's own count, kept across the resume
    (tmp_path / "old").mkdir()  # a run without it: the wall time comes from log.csv (seconds restart at a resume)
    (tmp_path / "old" / "log.csv").write_text("step,seconds\n20,10.0\n40,20.5\n60,4.0\n80,8.0\n")
    assert run_wall_seconds(tmp_path / "old") == 28.5
    meta = export(tmp_path / "run", tmp_path / "m.pt", "trained")
    assert meta["train_wall_s"] == round(wall, 1)
    state = torch.load(tmp_path / "m.pt", weights_only=True)
    assert "optimizer" not in state and "torch_rng" not in state and state["step"] == 3
    assert meta["temperature_source"] == "learned in training" and meta["train"]["seed"] == 0
    model = load_model(tmp_path / "m.pt")
    assert abs(float(model.temperature) - meta["temperature"]) < 1e-6
    with pytest.raises(ValueError, match="temperature must be one of"):
        export(tmp_path / "run", tmp_path / "x.pt", "guess")


def test_the_shipped_model_loads_and_grasps_a_real_ycb_target(ycb_dir):
    """The checkpoint in assets/ (a real trained model): its card's facts, and grasps on a real env view (YCB: skips
    without ``ACTIVEGRASP_YCB_DIR`` locally, fails in CI)."""
    import gymnasium as gym

    import activegrasp_env  # noqa: F401
    from activegrasp_env.observation import views_from_observation
    from policies.grasping.ebm.checkpoint import read_checkpoint
    from policies.grasping.ebm.policy import DEFAULT_CHECKPOINT, EBMGraspPolicy

    assert DEFAULT_CHECKPOINT.stat().st_size <= 20e6
    meta = read_checkpoint(DEFAULT_CHECKPOINT)["meta"]
    assert meta["step"] >= 1000 and meta["train_wall_s"] <= 2 * 3600
    assert (DEFAULT_CHECKPOINT.parent / "MODEL_CARD.md").is_file()
    env = gym.make("ActiveGrasp-YCB-v0", view_budget=0)
    try:
        obs, _ = env.reset(seed=0)
        rows, p = EBMGraspPolicy(sampler=SamplerConfig(num_grasps=128)).predict(views_from_observation(obs), 16, seed=0)
    finally:
        env.close()
    assert np.isfinite(rows).all() and ((p > 0) & (p < 1)).all() and np.all(np.diff(p) <= 1e-12)


def test_calibration_temperature_changes_reported_probabilities_not_the_energy(tmp_path):
    from dataclasses import asdict

    from activegrasp_env.point_sets import model_input_points
    from policies.grasping.ebm.policy import EBMGraspPolicy, load_model

    torch.manual_seed(0)
    model = GraspEnergyModel(SMALL_NET)
    with torch.no_grad():
        model.log_temperature.fill_(-0.5)
    save_checkpoint(tmp_path / "cal.pt", model, asdict(SMALL_NET), 1, meta={"calibration_temperature": 2.0})
    save_checkpoint(tmp_path / "plain.pt", model, asdict(SMALL_NET), 1, meta={})
    cal, plain = load_model(tmp_path / "cal.pt"), load_model(tmp_path / "plain.pt")
    assert cal.calibration_temperature == 2.0 and plain.calibration_temperature is None
    rng = np.random.default_rng(0)
    pts = model_input_points(rng.normal(size=(200, 3)) * 0.02 + [0.5, 0, 0.05], rng.normal(size=(300, 3)) * 0.1 + [0.5, 0, 0])
    scene = cal.encode(torch.as_tensor(pts, dtype=torch.float32)[None])
    T = torch.eye(4).repeat(1, 5, 1, 1)
    T[..., :3, 3] = torch.as_tensor(pts[:5, :3], dtype=torch.float32)
    w = torch.full((1, 5), 0.08)
    e_cal, e_plain = cal.energies(scene, T, w, 0.01)[0], plain.energies(scene, T, w, 0.01)[0]
    assert torch.equal(e_cal, e_plain)  # sampling sees the same energy
    a = cal.net.logits(scene, T, w, 0.01) / 2.0
    want = a[..., 0] - torch.logsumexp(torch.cat([a, torch.full_like(a[..., :1], float(np.log(2.0)))], -1), -1)
    torch.testing.assert_close(cal.calibrated_log_probs(scene, T, w, 0.01)[0], want)
    rows = np.c_[pts[:5, :3], np.tile([0, 0, 0, 1.0], (5, 1)), np.full(5, 0.08)]
    p_cal, p_plain = EBMGraspPolicy(cal).score(pts, rows), EBMGraspPolicy(plain).score(pts, rows)
    assert not np.allclose(p_cal, p_plain)
    save_checkpoint(tmp_path / "bad.pt", model, asdict(SMALL_NET), 1, meta={"calibration_temperature": -1})
    with pytest.raises(ValueError, match="calibration_temperature must be a positive number"):
        load_model(tmp_path / "bad.pt")


def test_energy_temperature_sharpens_sampling_but_not_the_reported_probability():
    from activegrasp_env.point_sets import model_input_points
    from policies.grasping.ebm.policy import EBMGraspPolicy

    torch.manual_seed(0)
    model = GraspEnergyModel(SMALL_NET).eval()
    model.calibration_temperature = 1.5
    rng = np.random.default_rng(0)
    pts = model_input_points(rng.normal(size=(200, 3)) * 0.02 + [0.5, 0, 0.05], rng.normal(size=(300, 3)) * 0.1 + [0.5, 0, 0])
    sampler = SamplerConfig(num_grasps=32, levels=3, steps_per_level=1, refine_steps=1)
    base, sharp = EBMGraspPolicy(model, sampler), EBMGraspPolicy(model, sampler, energy_temperature=0.2)
    assert float(model.temperature) == pytest.approx(1.0) and float(sharp.model.temperature) == pytest.approx(0.2)  # a copy
    rows = np.c_[pts[:6, :3], np.tile([0, 0, 0, 1.0], (6, 1)), np.full(6, 0.08)]
    np.testing.assert_array_equal(sharp.score(pts, rows), base.score(pts, rows))  # the calibrated p_S is unchanged
    scene = model.encode(torch.as_tensor(pts, dtype=torch.float32)[None])
    T, w = se3.rows_to_poses(torch.as_tensor(rows, dtype=torch.float32)[None])
    e1, e2 = model.energies(scene, T, w, 0.01)[0], sharp.model.energies(scene, T, w, 0.01)[0]
    assert (e2.max() - e2.min()) > (e1.max() - e1.min())  # the sampled energy is sharper
    assert not np.array_equal(sharp.from_points(pts, 8, seed=0)[0], base.from_points(pts, 8, seed=0)[0])
    for bad in (0, -1.0, float("nan"), True):
        with pytest.raises(ValueError, match="energy_temperature must be a finite number > 0"):
            EBMGraspPolicy(model, sampler, energy_temperature=bad)


def test_ece_floor_of_a_calibrated_model_shrinks_with_the_sample():
    from policies.grasping.ebm.calibration import ece_floor

    rng = np.random.default_rng(0)
    small, large = rng.uniform(0.5, 1.0, 60), rng.uniform(0.5, 1.0, 6000)
    med_s, p95_s = ece_floor(small, draws=400)
    med_l, _ = ece_floor(large, draws=100)
    assert 0.05 < med_s < p95_s < 0.25 and med_l < 0.02  # ~1 / sqrt(n) per bin
    assert np.isnan(ece_floor(np.array([]))[0])


def test_energy_eval_speed_times_a_small_network_and_rejects_bad_sizes():
    from benchmarks.speed.energy_eval import main, time_evaluation

    assert 0 < time_evaluation(8, 16, threads=1, repeats=1, grasps=8) < 30
    with pytest.raises(SystemExit, match="expected CHANNELS/HIDDEN"):
        main(["--sizes", "32x128"])


def test_antithetic_pairs_start_together_and_take_opposite_noise():
    """``SamplerConfig(antithetic=True)`` (a variance reduction tried for ActiveGrasp): grasps 2i and 2i + 1 start
    from one pose and get opposite Langevin noise; the default draws every grasp independently."""
    from policies.grasping.ebm.sampler import _noise

    pts = torch.rand(1, 50, 4)
    pts[..., 3] = 1.0
    T = initial_grasps(pts, 8, SamplerConfig(antithetic=True), torch.Generator().manual_seed(0))
    assert torch.equal(T[0, 0::2], T[0, 1::2]) and not torch.equal(T[0, 0], T[0, 2])
    eps = _noise((1, 8, 6), torch.Generator().manual_seed(1), torch.float64, True)
    assert torch.equal(eps[0, 0::2], -eps[0, 1::2])
    plain = initial_grasps(pts, 8, SamplerConfig(), torch.Generator().manual_seed(0))
    assert not torch.equal(plain[0, 0], plain[0, 1])
    with pytest.raises(ValueError, match="even number of grasps, got 7"):
        initial_grasps(pts, 7, SamplerConfig(antithetic=True))


def test_the_ebm_policy_leaves_out_grasps_outside_the_action_bounds():
    """A sampled grasp below the table (z < -0.1 m, the action space's bound) would make the env reject the whole
    grasp list (one paper100 trial crashed so); the policy ranks only the rows within the bounds."""
    from activegrasp_env.actions import GRASP_HIGH, GRASP_LOW
    from activegrasp_env.point_sets import model_input_points
    from policies.grasping.ebm.policy import EBMGraspPolicy, inside_action_bounds

    rows = torch.tensor([[0.5, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0, 0.08], [0.5, 0.0, -0.12, 1.0, 0.0, 0.0, 0.0, 0.08],
                         [1.6, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0, 0.08]])
    assert inside_action_bounds(rows).tolist() == [True, False, False]
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    tgt = rng.normal(size=(300, 3)) * 0.02 + [0.5, 0.0, -0.095]  # the target at the bound: about half the samples fall out
    bg = np.c_[rng.uniform(0.35, 0.65, size=(600, 2)), np.full(600, -0.1)]
    policy = EBMGraspPolicy(GraspEnergyModel(SMALL_NET).eval(), SamplerConfig(num_grasps=64, levels=3, steps_per_level=1, refine_steps=1))
    out, p = policy.from_points(model_input_points(tgt, bg), 64, seed=0)
    kept = ~np.isnan(out[:, 0])
    assert 0 < kept.sum() < 64, kept.sum()  # some were left out, the rest are ranked
    assert np.all((out[kept] >= GRASP_LOW) & (out[kept] <= GRASP_HIGH)) and np.isnan(p[~kept]).all()


def test_datasets_are_joined_only_when_their_validation_objects_and_codes_agree(tmp_path):
    import json

    from policies.grasping.dataset import GraspDataset, open_split
    from policies.grasping.ebm.training import TrainConfig, main, train

    a, b = _tiny_dataset(tmp_path / "a"), _tiny_dataset(tmp_path / "b")
    joined = open_split([a, b], "train")
    assert len(joined) == 4 and len(open_split(a)) == 2 and isinstance(open_split(str(a)), GraspDataset)
    assert torch.equal(joined[2]["grasps"], GraspDataset(b)[0]["grasps"])
    cfg = TrainConfig(network=SMALL_NET, scenes_per_step=2, grasps_per_scene=4, sdf_points=16, checkpoint_every=1, log_every=1)
    ck = torch.load(train([a, b], tmp_path / "run", cfg, steps=1, progress=False), weights_only=True)
    assert ck["meta"]["data"] == [str(a), str(b)] and ck["meta"]["train_scenes"] == 4
    assert json.loads((tmp_path / "run" / "config.json").read_text())["data"] == [str(a), str(b)]
    assert main(["--data", str(a), str(b), "--out", str(tmp_path / "cli"), "--steps", "1", "--no-progress"]) == 0
    # another validation split, or other label codes: a clear error naming the field, never a silent join
    m = json.loads((b / "manifest.json").read_text())
    (b / "manifest.json").write_text(json.dumps({**m, "split": {"test": False, "val_objects": ["procedural/000"]}}))
    with pytest.raises(ValueError, match="different validation objects"):
        open_split([a, b])
    # other object sets join when the objects they share have the same split (the hash rule of `data generate`)
    wide = {**m, "object_set": "shapes", "objects": ["procedural/000", "primitives/slab_00"],
            "split": {"test": False, "val_objects": ["primitives/slab_00"]}}
    (a / "manifest.json").write_text(json.dumps({**json.loads((a / "manifest.json").read_text()),
                                                  "objects": ["procedural/000", "procedural/001"]}))
    (b / "manifest.json").write_text(json.dumps(wide))
    assert len(open_split([a, b])) == 4
    (b / "manifest.json").write_text(json.dumps({**wide, "split": {"test": False, "val_objects": ["procedural/000"]}}))
    with pytest.raises(ValueError, match="different validation objects.*procedural/000"):
        open_split([a, b])
    (b / "manifest.json").write_text(json.dumps({**m, "sources": ["antipodal", "on_policy"]}))
    with pytest.raises(ValueError, match="differ in 'sources'"):
        open_split([a, b])
    assert main(["--data", str(a), str(b), "--out", str(tmp_path / "bad"), "--steps", "1", "--no-progress"]) == 2
    with pytest.raises(ValueError, match="at least one"):
        open_split([])


def test_a_run_started_from_a_model_begins_at_its_weights_and_records_it(tmp_path):
    from policies.grasping.ebm.export import export
    from policies.grasping.ebm.training import TrainConfig, main, train

    data = _tiny_dataset(tmp_path)
    cfg = TrainConfig(network=SMALL_NET, scenes_per_step=2, grasps_per_scene=4, sdf_points=16, checkpoint_every=1, log_every=1)
    train(data, tmp_path / "first", cfg, steps=2, progress=False)
    export(tmp_path / "first", tmp_path / "first.pt", "trained")
    # 0 steps from the model: the same weights; its file and compute are recorded
    zero = torch.load(train(data, tmp_path / "warm0", cfg, steps=0, progress=False, init=tmp_path / "first.pt"), weights_only=True)
    first = torch.load(tmp_path / "first.pt", weights_only=True)
    for k in first["model"]:
        assert torch.equal(zero["model"][k], first["model"][k]), k
    assert zero["step"] == 0 and zero["meta"]["init"]["step"] == 2 and zero["meta"]["init"]["train_wall_s"] > 0
    assert len(zero["meta"]["init"]["sha256"]) == 64
    # trained on from there, then resumed without --init: still recorded
    train(data, tmp_path / "warm", cfg, steps=1, progress=False, init=tmp_path / "first.pt")
    resumed = torch.load(train(data, tmp_path / "warm", cfg, steps=2, progress=False), weights_only=True)
    assert resumed["step"] == 2 and resumed["meta"]["init"]["path"] == str(tmp_path / "first.pt")
    with pytest.raises(ValueError, match="did not start from"):
        train(data, tmp_path / "first", cfg, steps=3, progress=False, init=tmp_path / "first.pt")
    big = TrainConfig(network=NetworkConfig(channels=8, hidden=16), scenes_per_step=2, grasps_per_scene=4, sdf_points=16)
    with pytest.raises(ValueError, match="made for network"):
        train(data, tmp_path / "other", big, steps=1, progress=False, init=tmp_path / "first.pt")
    assert main(["--data", str(data), "--out", str(tmp_path / "cli"), "--steps", "0", "--init", str(tmp_path / "first.pt"),
                 "--hidden", "999", "--no-progress"]) == 2
