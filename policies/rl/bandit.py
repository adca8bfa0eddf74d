"""The view choice learned as a one-decision bandit from recorded outcomes (issue 33's faster route).

With one chosen view after the fixed initial views (``view_budget = 1``, the ``occluded`` protocols), a trial is
one decision: which candidate to look from. A view-outcome table (``activegrasp bench table``) records, for each of
its trials, the outcome of R grasps after the view from each of its K candidates, so it holds the reward of *every*
action the table offers, not only of one taken action: a full-information contextual bandit. This module fits the
RL agent's own network (:class:`~policies.rl.features.ViewSelectionExtractor` and MaskablePPO's heads, the sizes of
an :class:`~policies.rl.training.RLTrainConfig`) to those rewards, so the result is an ordinary agent:

* the policy maximises the expected success ``sum_a pi(a | s) r(s, a)`` over each trial's table candidates (its
  other actions masked, as :class:`~policies.views.rl.RLViewSelector` masks the grasp action), plus
  ``ent_coef`` times the policy's entropy; ``r(s, a)`` is the fraction of the R grasps that succeeded;
* the value head learns the policy's expected success (``vf_coef``), which is what PPO's critic predicts, so
  on-line fine-tuning with ``activegrasp train rl --out RUN`` starts from a consistent critic;
* the samples are split by scene into training and validation (``val_fraction``); every epoch's expected success
  of the policy's *greedy* choice on both, against a random table candidate's and the best candidate's, is the
  learning curve (``curve.json``, and ``bandit_curve.png`` through :func:`plot_curve`).

It never touches the simulator: the samples (encoded observations, candidate actions, rewards) come from
``benchmarks.table_bandit``, which rebuilds each trial's post-initial-view observation from the table's protocol.
The run directory is the one ``activegrasp train rl`` writes (``config.json``, ``agent.zip`` with tensors only,
``agent.json``), with ``num_timesteps = 0`` on-line steps, so ``rl:RUN`` selects with it and ``train rl`` resumes it.
"""
from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from activegrasp_env.files import atomic_path, atomic_write_text

from .training import AGENT_FORMAT, RLTrainConfig


@dataclass(frozen=True)
class BanditSample:
    """One recorded decision: the agent's encoded observation and the reward of each action the table offers."""

    observation: dict
    """The :class:`~policies.rl.view_selection.ObservationEncoder` output of the post-initial-view observation."""
    actions: np.ndarray
    """(A,) the env's candidate indices the table recorded."""
    rewards: np.ndarray
    """(A,) success fraction of the R grasps after each of those views."""
    group: str
    """Which scene it comes from (the training/validation split keeps a scene on one side)."""


@dataclass(frozen=True)
class BanditConfig:
    """Settings of a bandit fit (kept in the run's ``agent.json`` under ``"bandit"``)."""

    epochs: int = 200
    """Full passes over the training samples."""
    batch_size: int = 32
    """Samples per gradient step."""
    learning_rate: float = 3e-4
    """Adam learning rate (the one PPO then continues with, ``RLTrainConfig.learning_rate``, is separate)."""
    ent_coef: float = 0.01
    """Entropy bonus of the policy (nats)."""
    vf_coef: float = 0.5
    """Weight of the value head's squared error."""
    val_fraction: float = 0.25
    """Fraction of the scenes held out for the validation curve (0: none)."""
    seed: int = 0
    """Seeds the split, the network's initial weights and the minibatch order."""

    def __post_init__(self):
        for name in ("epochs", "batch_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        for name in ("learning_rate", "ent_coef", "vf_coef"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction!r}")


def split_groups(groups: list[str], val_fraction: float, seed: int) -> set[str]:
    """The validation groups: a seeded ``round(val_fraction * n)`` of the distinct groups (at least one when
    ``val_fraction > 0`` and there are two or more)."""
    names = sorted(set(groups))
    n_val = int(round(val_fraction * len(names)))
    if val_fraction > 0 and len(names) >= 2:
        n_val = min(max(n_val, 1), len(names) - 1)
    order = np.random.default_rng([3, int(seed)]).permutation(len(names))
    return {names[i] for i in order[:n_val]}


def make_policy(cfg: RLTrainConfig, num_candidates: int, num_slots: int, learning_rate: float):
    """A MaskablePPO actor-critic policy of the run's sizes (what ``train rl`` builds and ``rl:`` loads)."""
    import gymnasium as gym
    from sb3_contrib.common.maskable.policies import MaskableMultiInputActorCriticPolicy
    from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
    from stable_baselines3.common.vec_env import VecTransposeImage

    from .features import ViewSelectionExtractor
    from .view_selection import observation_space

    space = observation_space(num_candidates, num_slots, cfg.view_budget, cfg.image_size, ("rgb", "depth", "mask"))
    if is_image_space(space["image"]) and not is_image_space_channels_first(space["image"]):
        space["image"] = VecTransposeImage.transpose_space(space["image"])
    return MaskableMultiInputActorCriticPolicy(
        space, gym.spaces.Discrete(num_candidates + 1), lambda _: float(learning_rate),
        net_arch=list(cfg.net_arch), features_extractor_class=ViewSelectionExtractor,
        features_extractor_kwargs=dict(cnn_dim=cfg.cnn_dim, mlp_dim=cfg.mlp_dim),
    )


def _batch(policy, samples: list[BanditSample], num_candidates: int):
    """(observation tensors, action mask (N, K+1) bool, reward matrix (N, K+1) float) of some samples."""
    import torch

    keys = samples[0].observation.keys()
    obs = {k: np.stack([np.asarray(s.observation[k]) for s in samples]) for k in keys}
    obs_t, _ = policy.obs_to_tensor(obs)
    mask = np.zeros((len(samples), num_candidates + 1), bool)
    reward = np.zeros((len(samples), num_candidates + 1), np.float32)
    for i, s in enumerate(samples):
        mask[i, s.actions] = True
        reward[i, s.actions] = s.rewards
    return obs_t, mask, torch.as_tensor(reward)


def _evaluate(policy, samples: list[BanditSample], num_candidates: int) -> dict:
    """Expected success of the greedy choice, of a random table candidate and of the best one (per sample mean)."""
    import torch

    if not samples:
        return {}
    with torch.no_grad():
        obs_t, mask, reward = _batch(policy, samples, num_candidates)
        logits = policy.get_distribution(obs_t, action_masks=mask).distribution.logits
        greedy = logits.argmax(dim=1)
    r = reward.numpy()
    chosen = r[np.arange(len(samples)), greedy.numpy()]
    return {"greedy": float(chosen.mean()), "random": float(np.mean([s.rewards.mean() for s in samples])),
            "best": float(np.mean([s.rewards.max() for s in samples])), "n": len(samples)}


def fit_bandit(samples: list[BanditSample], run: str | Path, train_cfg: RLTrainConfig, cfg: BanditConfig = BanditConfig(),
               num_candidates: int = 128, num_slots: int = 2, source: dict | None = None, progress: bool = True) -> dict:
    """Fit the agent's network to recorded rewards and write the run directory ``run`` (module docstring).
    ``source``: what the samples were made from (table, protocol, grasp policy), kept in ``agent.json``.
    Returns the summary (final training and validation figures)."""
    import torch
    from tqdm import tqdm

    if not samples:
        raise ValueError("no samples to fit: the table has no trials with recorded candidates")
    bad = [i for i, s in enumerate(samples) if len(s.actions) == 0 or len(s.actions) != len(s.rewards)
           or np.any(np.asarray(s.actions) < 0) or np.any(np.asarray(s.actions) >= num_candidates)]
    if bad:
        raise ValueError(f"samples {bad[:5]} have no actions, actions and rewards of different lengths, or actions "
                         f"outside 0..{num_candidates - 1}")
    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    val_groups = split_groups([s.group for s in samples], cfg.val_fraction, cfg.seed)
    train_s = [s for s in samples if s.group not in val_groups]
    val_s = [s for s in samples if s.group in val_groups]
    torch.manual_seed(cfg.seed)
    policy = make_policy(train_cfg, num_candidates, num_slots, cfg.learning_rate)
    opt = policy.optimizer  # Adam over the policy's parameters, as PPO's: saved with it, so a resume continues it
    for g in opt.param_groups:
        g["lr"] = cfg.learning_rate
    rng = np.random.default_rng([4, cfg.seed])
    curve = []
    t0 = time.perf_counter()
    bar = tqdm(range(cfg.epochs), desc="bandit", unit="epoch", disable=not progress, dynamic_ncols=True)
    for epoch in bar:
        policy.set_training_mode(True)
        order = rng.permutation(len(train_s))
        losses = []
        for start in range(0, len(order), cfg.batch_size):
            batch = [train_s[i] for i in order[start:start + cfg.batch_size]]
            obs_t, mask, reward = _batch(policy, batch, num_candidates)
            dist = policy.get_distribution(obs_t, action_masks=mask)
            probs = dist.distribution.probs
            expected = (probs * reward).sum(dim=1)
            entropy = dist.entropy()
            value = policy.predict_values(obs_t).squeeze(1)
            loss = -expected.mean() - cfg.ent_coef * entropy.mean() + cfg.vf_coef * ((value - expected.detach()) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        policy.set_training_mode(False)
        row = {"epoch": epoch + 1, "loss": float(np.mean(losses)), "train": _evaluate(policy, train_s, num_candidates),
               "val": _evaluate(policy, val_s, num_candidates)}
        curve.append(row)
        bar.set_postfix(train=f"{row['train']['greedy']:.3f}", val=f"{row['val'].get('greedy', float('nan')):.3f}")
    wall = time.perf_counter() - t0
    _save(run, policy, train_cfg, cfg, num_candidates, num_slots, wall, source, curve, sorted(val_groups))
    last = curve[-1]
    return {"run": str(run), "samples": len(samples), "train_samples": len(train_s), "val_samples": len(val_s),
            "epochs": cfg.epochs, "wall_s": round(wall, 2), "train": last["train"], "val": last["val"]}


def _save(run: Path, policy, train_cfg: RLTrainConfig, cfg: BanditConfig, num_candidates: int, num_slots: int,
          wall: float, source: dict | None, curve: list[dict], val_groups: list[str]) -> None:
    from stable_baselines3.common.save_util import save_to_zip_file

    with atomic_path(run / "agent.zip", suffix=".zip") as tmp:
        save_to_zip_file(tmp, params={"policy": policy.state_dict(), "policy.optimizer": policy.optimizer.state_dict()})
    meta = {"format": AGENT_FORMAT, "config": train_cfg.to_dict(), "num_timesteps": 0, "train_wall_s": 0.0,
            "num_candidates": int(num_candidates), "num_slots": int(num_slots), "channels": ["rgb", "depth", "mask"],
            "depth_range": [0.1, 1.2],
            "bandit": {"config": dataclasses.asdict(cfg), "wall_s": round(wall, 2), "source": source or {},
                       "val_groups": val_groups, "final": curve[-1]}}
    atomic_write_text(run / "config.json", json.dumps(train_cfg.to_dict(), indent=2) + "\n")
    atomic_write_text(run / "agent.json", json.dumps(meta, indent=2) + "\n")
    atomic_write_text(run / "bandit_curve.json", json.dumps(curve) + "\n")


def plot_curve(run: str | Path, out: str | Path | None = None) -> Path:
    """``bandit_curve.png``: the greedy choice's expected success per epoch on the training and validation
    samples, with a random table candidate's and the best candidate's levels drawn on it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run)
    curve = json.loads((run / "bandit_curve.json").read_text())
    out = Path(out) if out else run / "bandit_curve.png"
    ep = [c["epoch"] for c in curve]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for part, colour in (("train", "C0"), ("val", "C1")):
        if curve[-1][part]:
            ax.plot(ep, [c[part]["greedy"] for c in curve], color=colour, label=f"{part}: greedy choice")
            ax.axhline(curve[-1][part]["random"], color=colour, ls="--", lw=1, label=f"{part}: random candidate")
            ax.axhline(curve[-1][part]["best"], color=colour, ls=":", lw=1, label=f"{part}: best candidate")
    ax.set_xlabel("epoch")
    ax.set_ylabel("expected success (table)")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(run.name)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
