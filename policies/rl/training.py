
"""``activegrasp train rl``: a MaskablePPO view-selection agent (sb3-contrib) on :class:`ViewSelectionEnv`.
::

    activegrasp train rl --env ActiveGrasp-Procedural-v0 --steps 20000 --workers 2 --out runs/rl_main
    activegrasp train rl --out runs/rl_main --steps 40000       # resume the same run to 40k steps
    tensorboard --logdir runs/rl_main/tb

The run directory holds ``config.json`` (the :class:`RLTrainConfig`), ``agent.zip`` (the latest SB3 save,
written at the end of each rollout, and what a resume continues from), ``agent.json`` (what the agent was
trained on and for how long: what :class:`policies.views.rl.RLViewSelector` needs to rebuild it),
``checkpoints/agent_<steps>.zip``, ``monitor.csv`` (one row per episode), ``progress.csv`` (PPO statistics per
rollout; ``monitor_resume*.csv`` and ``progress_resume<steps>.csv`` for each resumed sitting), ``sittings.jsonl``,
TensorBoard event files, and ``learning_curve.png`` (``python -m policies.rl.curve RUN``).

The agent chooses among the candidate views for the whole view budget (``early_grasp=False``: the protocol
of the benchmark and of every hand-made selector); the grasp that ends an episode comes from
``--grasp-policy`` (default ``antipodal``: cheap, so the steps go to the views), and the reward is the env's
(1 for a success). Workers are ``SubprocVecEnv`` processes started with ``spawn``. A resume rebuilds the
model from ``config.json`` and loads only tensors from ``agent.zip`` (``set_parameters``, which reads them
with ``weights_only=True``), never the zip's pickled Python objects.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from activegrasp_env.files import atomic_path, atomic_write_text
from activegrasp_env.ids import ENV_IDS, VIEW_SELECTION_ENV_IDS
from activegrasp_env.naming import did_you_mean

ENV_ALIASES = {**{v: k for k, v in ENV_IDS.items()}, **{v: k for k, v in VIEW_SELECTION_ENV_IDS.items()}}
"""--env values -> object set (the base env ids and the view-selection ids name the same thing)."""
AGENT_FORMAT = "activegrasp-rl-agent/1"
RESUMABLE = ("steps", "workers")
"""Settings a resume may change: the target step count, and the number of workers (throughput; each sitting
seeds its workers afresh anyway, :func:`sitting_seed`)."""


@dataclass(frozen=True)
class RLTrainConfig:
    """Settings of an RL training run (saved as ``config.json``; a resume must not change them, except the
    :data:`RESUMABLE` ones, ``steps`` and ``workers``)."""

    env: str = "ActiveGrasp-Procedural-v0"
    """Env id: ``ActiveGrasp-Procedural-v0`` (offline) or ``ActiveGrasp-YCB-v0`` (or their ViewSelection ids)."""
    steps: int = 20_000
    """Total environment steps (over all workers) the run trains to."""
    workers: int = 2
    """Env worker processes (``SubprocVecEnv``, spawn); 1 runs the env in this process."""
    seed: int = 0
    """Seeds the agent, each worker's env (``seed + i``) and the scenes."""
    num_objects: int = 10
    """Objects per scene."""
    scene_pool: str | None = None
    """A scene pool the resets draw from, instead of the env's default (its shipped pool where it fits
    ``num_objects``, else scenes generated at each reset): a directory with ``index.json`` (e.g. from
    ``python -m benchmarks.make_scenes --out DIR``) or an index file of (scene, target) pairs, e.g. the training
    protocol ``occluded-train``'s, ``assets/scenes/pool/procedural/occluded.json``
    (``python -m benchmarks.protocol_pool``)."""
    num_initial_views: int = 2
    """Fixed initial views before the agent chooses (the paper protocols use 2, ``occluded`` 1)."""
    initial_eyes: tuple[tuple[float, float, float], ...] | None = None
    """Where the fixed initial views are taken from (one camera position per initial view, as a protocol's
    ``[env] initial_eyes``, e.g. ``sideview``'s ``((0.25, -0.4, 0.15),)``); None: the paper's."""
    view_budget: int = 2
    """Active views per episode (the paper protocols use 2, ``occluded`` 1; the agent only runs where its
    initial views plus budget are at most what it was trained with)."""
    grasp_policy: str = "antipodal"
    """Grasp policy that ends each training episode (a name of :mod:`policies.grasping.registry`)."""
    image_size: int = 64
    """Side of the wrapper's image observation."""
    n_steps: int = 64
    """Rollout length per worker between updates."""
    batch_size: int = 64
    """Minibatch size of the PPO update."""
    n_epochs: int = 4
    """PPO epochs per rollout."""
    learning_rate: float = 3e-4
    """Adam learning rate."""
    gamma: float = 0.99
    """Discount factor (episodes are view_budget + 1 steps long)."""
    ent_coef: float = 0.01
    """Entropy bonus."""
    cnn_dim: int = 128
    """Image features of :class:`~policies.rl.features.ViewSelectionExtractor`."""
    mlp_dim: int = 128
    """Geometry features of the extractor."""
    net_arch: tuple[int, ...] = (128,)
    """Hidden layers of the policy and value heads."""
    checkpoint_every: int = 2048
    """Steps between kept checkpoints (``checkpoints/agent_<steps>.zip``)."""
    torch_threads: int = 1
    """torch threads of the learner (the workers use 1 each)."""

    def __post_init__(self):
        if self.env not in ENV_ALIASES:
            raise ValueError(f"unknown env {self.env!r}{did_you_mean(self.env, ENV_ALIASES)}; allowed: "
                             f"{sorted(ENV_ALIASES)}")
        for name in ("steps", "workers", "num_objects", "image_size", "n_steps", "batch_size", "n_epochs",
                     "cnn_dim", "mlp_dim", "checkpoint_every", "torch_threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if self.scene_pool is not None and not isinstance(self.scene_pool, str):
            raise ValueError(f"scene_pool must be a directory path (str) or None, got {self.scene_pool!r}")
        if isinstance(self.view_budget, bool) or not isinstance(self.view_budget, int) or self.view_budget < 1:
            raise ValueError(f"view_budget must be a positive integer, got {self.view_budget!r}")
        if isinstance(self.num_initial_views, bool) or self.num_initial_views not in (1, 2):
            raise ValueError(f"num_initial_views must be 1 or 2 (the env's fixed initial views), got "
                             f"{self.num_initial_views!r}")
        if self.initial_eyes is not None:  # the shape here; the env checks that the eyes lie around the table
            import numpy as np

            what = (f"initial_eyes must be {self.num_initial_views} camera position(s) (x, y, z) in metres, one per "
                    f"initial view (num_initial_views = {self.num_initial_views})")
            try:
                eyes = np.asarray(self.initial_eyes, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"{what}, got {self.initial_eyes!r}") from None
            if eyes.shape != (self.num_initial_views, 3) or not np.all(np.isfinite(eyes)):
                raise ValueError(f"{what}, got {self.initial_eyes!r}")
            object.__setattr__(self, "initial_eyes", tuple(tuple(float(v) for v in e) for e in eyes))

    @property
    def object_set(self) -> str:
        return ENV_ALIASES[self.env]

    def env_kwargs(self) -> dict:
        """Keyword arguments of :func:`~policies.rl.view_selection.make_view_selection_env` for one worker."""
        kw = {"object_set": self.object_set, "num_objects": self.num_objects, "view_budget": self.view_budget,
              "num_initial_views": self.num_initial_views,
              "grasp_policy": self.grasp_policy, "image_size": self.image_size, "early_grasp": False}
        if self.scene_pool is not None:
            kw.update(scene_source="pool", scene_pool=str(self.scene_pool))
        if self.initial_eyes is not None:
            kw["initial_eyes"] = self.initial_eyes
        return kw

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["net_arch"] = list(self.net_arch)
        if self.initial_eyes is None:
            del d["initial_eyes"]  # older runs' config.json have no such key, and resume unchanged
        else:
            d["initial_eyes"] = [list(e) for e in self.initial_eyes]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "RLTrainConfig":
        allowed = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - allowed)
        if unknown:
            raise ValueError(f"unknown RL config key(s) {unknown}; allowed: {sorted(allowed)}")
        d = dict(d)
        if "net_arch" in d:
            d["net_arch"] = tuple(int(x) for x in d["net_arch"])
        if d.get("initial_eyes") is not None:
            d["initial_eyes"] = tuple(tuple(float(v) for v in e) for e in d["initial_eyes"])
        return cls(**d)


def _make_env(kwargs: dict, seed: int):
    """A picklable env factory for a worker (module-level, so ``spawn`` can import it)."""

    def thunk():
        import torch

        torch.set_num_threads(1)
        from policies.rl.view_selection import make_view_selection_env

        env = make_view_selection_env(**kwargs)
        env.reset(seed=seed)
        return env

    return thunk


def sitting_seed(seed: int, start_steps: int) -> int:
    """The seed of a sitting that starts at ``start_steps``: the run's ``seed`` for the first sitting, else one
    derived from (seed, start_steps). A resumed sitting therefore draws new scenes and new exploration noise
    instead of replaying the first sitting's streams from their start, and it is still reproducible."""
    if start_steps == 0:
        return int(seed)
    import numpy as np

    return int(np.random.SeedSequence([int(seed), int(start_steps)]).generate_state(1)[0] % (2**31 - 1))


def make_workers(cfg: RLTrainConfig, monitor_file: str | None = None, seed: int | None = None):
    """The workers' VecEnv (SubprocVecEnv with spawn when ``cfg.workers > 1``), wrapped in a VecMonitor; worker
    ``i`` is seeded ``seed + i`` (default ``cfg.seed``)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    seed = cfg.seed if seed is None else int(seed)
    fns = [_make_env(cfg.env_kwargs(), seed + i) for i in range(cfg.workers)]
    venv = SubprocVecEnv(fns, start_method="spawn") if cfg.workers > 1 else DummyVecEnv(fns)
    venv.seed(seed)
    return VecMonitor(venv, filename=monitor_file, info_keywords=("outcome",))


def build_model(cfg: RLTrainConfig, venv, seed: int | None = None):
    """A fresh MaskablePPO with the run's settings and :class:`~policies.rl.features.ViewSelectionExtractor`
    (seeded ``seed``, default ``cfg.seed``)."""
    from sb3_contrib import MaskablePPO

    from .features import ViewSelectionExtractor

    return MaskablePPO(
        "MultiInputPolicy", venv, n_steps=cfg.n_steps, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs,
        learning_rate=cfg.learning_rate, gamma=cfg.gamma, ent_coef=cfg.ent_coef, seed=cfg.seed if seed is None else int(seed), verbose=0,
        device="cpu", tensorboard_log=None,
        policy_kwargs=dict(features_extractor_class=ViewSelectionExtractor,
                           features_extractor_kwargs=dict(cnn_dim=cfg.cnn_dim, mlp_dim=cfg.mlp_dim),
                           net_arch=list(cfg.net_arch)),
    )


def agent_metadata(cfg: RLTrainConfig, model, wall_s: float) -> dict:
    """What :class:`policies.views.rl.RLViewSelector` needs to rebuild the policy without unpickling."""
    venv = model.get_env()
    return {
        "format": AGENT_FORMAT,
        "config": cfg.to_dict(),
        "num_timesteps": int(model.num_timesteps),
        "train_wall_s": round(float(wall_s), 2),
        "num_candidates": int(venv.action_space.n) - 1,
        "num_slots": int(venv.observation_space["view_valid"].shape[0]),
        "channels": ["rgb", "depth", "mask"],
        "depth_range": [0.1, 1.2],
    }


def _write_json(path: Path, data: dict) -> None:
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def save_agent(run: Path, cfg: RLTrainConfig, model, wall_s: float, keep: bool = False) -> Path:
    """``agent.zip`` + ``agent.json`` (atomically); with ``keep`` also ``checkpoints/agent_<steps>.zip``."""
    with atomic_path(run / "agent.zip", suffix=".zip") as tmp:
        model.save(tmp)
    _write_json(run / "agent.json", agent_metadata(cfg, model, wall_s))
    if keep:
        (run / "checkpoints").mkdir(exist_ok=True)
        model.save(run / "checkpoints" / f"agent_{model.num_timesteps}.zip")
    return run / "agent.zip"


def _callback(run: Path, cfg: RLTrainConfig, start_steps: int, wall0: float, t0: float, progress: bool):
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class RunCallback(BaseCallback):
        """Progress bar, and the latest agent saved after every rollout (a kill loses at most one rollout)."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=cfg.steps, initial=start_steps, unit="step", desc="train rl", disable=not progress,
                            dynamic_ncols=True)
            self.next_keep = (start_steps // cfg.checkpoint_every + 1) * cfg.checkpoint_every

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_rollout_end(self) -> None:
            keep = self.num_timesteps >= self.next_keep
            if keep:
                self.next_keep += cfg.checkpoint_every
            save_agent(run, cfg, self.model, wall0 + time.perf_counter() - t0, keep=keep)
            ep = [e["r"] for e in self.model.ep_info_buffer]
            if ep:
                self.bar.set_postfix(success=f"{sum(ep) / len(ep):.2f}")

        def _on_training_end(self) -> None:
            self.bar.close()

    return RunCallback()


def check_resume(saved: RLTrainConfig, given: RLTrainConfig, run: str | os.PathLike = "the run") -> None:
    """ValueError naming every setting that differs between a run's saved config and a resume's, other than
    the :data:`RESUMABLE` ones."""
    diff = {k: (getattr(saved, k), getattr(given, k)) for k in (f.name for f in dataclasses.fields(saved))
            if k not in RESUMABLE and getattr(saved, k) != getattr(given, k)}
    if diff:
        raise ValueError(f"{run} was started with other settings {diff} (saved, given); use a new --out, or the "
                         f"same settings (only {' and '.join('--' + k for k in RESUMABLE)} may change on a resume)")


def train(cfg: RLTrainConfig, run: str | os.PathLike, progress: bool = True) -> dict:
    """Train (or resume) a run to ``cfg.steps`` steps; returns a summary (steps, wall time, steps/s)."""
    import torch
    from stable_baselines3.common.logger import CSVOutputFormat, Logger, TensorBoardOutputFormat

    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    cfg_file = run / "config.json"
    resume = (run / "agent.zip").exists() and (run / "agent.json").exists()
    if cfg_file.exists():
        check_resume(RLTrainConfig.from_dict(json.loads(cfg_file.read_text())), cfg, run)
    meta = json.loads((run / "agent.json").read_text()) if resume else {}
    start_steps = int(meta.get("num_timesteps", 0))
    wall0 = float(meta.get("train_wall_s", 0.0))
    seed = sitting_seed(cfg.seed, start_steps)
    _write_json(cfg_file, cfg.to_dict())
    with open(run / "sittings.jsonl", "a") as f:  # one line per sitting: where it started, how, with what seed
        f.write(json.dumps({"start_steps": start_steps, "target_steps": cfg.steps, "workers": cfg.workers,
                            "seed": seed, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}) + "\n")
    torch.set_num_threads(cfg.torch_threads)
    venv = make_workers(cfg, str(run / "monitor.csv") if not resume else str(run / f"monitor_resume{int(time.time())}.csv"),
                        seed=seed)
    logger = None
    try:
        model = build_model(cfg, venv, seed=seed)
        if resume:
            model.set_parameters(str(run / "agent.zip"), exact_match=True, device="cpu")
            model.num_timesteps = start_steps
        # One progress CSV per sitting (SB3's own "csv" format would truncate progress.csv on each resume).
        csv_file = run / ("progress.csv" if not resume else f"progress_resume{start_steps}.csv")
        formats = [CSVOutputFormat(str(csv_file))] + ([TensorBoardOutputFormat(str(run))] if _has_tensorboard() else [])
        logger = Logger(str(run), formats)
        model.set_logger(logger)
        t0 = time.perf_counter()
        remaining = cfg.steps - start_steps
        if remaining > 0:
            model.learn(total_timesteps=remaining, reset_num_timesteps=not resume,
                        callback=_callback(run, cfg, start_steps, wall0, t0, progress))
        elapsed = time.perf_counter() - t0
        save_agent(run, cfg, model, wall0 + elapsed)
    finally:
        venv.close()
        if logger is not None:
            logger.close()  # progress.csv and the event file (SB3 leaves them open)
    done = int(model.num_timesteps) - start_steps
    summary = {"run": str(run), "num_timesteps": int(model.num_timesteps), "steps_this_sitting": done,
               "wall_s_this_sitting": round(elapsed, 2), "steps_per_s": round(done / elapsed, 3) if elapsed > 0 and done else None,
               "train_wall_s": round(wall0 + elapsed, 2), "workers": cfg.workers}
    _write_json(run / f"summary_{int(model.num_timesteps)}.json", summary)
    return summary


def _has_tensorboard() -> bool:
    import importlib.util

    return importlib.util.find_spec("tensorboard") is not None or importlib.util.find_spec("tensorboardX") is not None


def main(argv: list[str] | None = None) -> int:
    """``activegrasp train rl``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    d = RLTrainConfig()
    ap = argparse.ArgumentParser(prog="activegrasp train rl", description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="run directory (created; an existing one is resumed)")
    ap.add_argument("--env", default=None, help=f"env id (default {d.env}); one of {sorted(ENV_ALIASES)}")
    ap.add_argument("--steps", type=int, default=None, help=f"total env steps (default {d.steps})")
    ap.add_argument("--workers", type=int, default=None, help=f"env worker processes (default {d.workers})")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--grasp-policy", default=None, help=f"grasp policy ending each episode (default {d.grasp_policy})")
    ap.add_argument("--num-objects", type=int, default=None)
    ap.add_argument("--scene-pool", default=None,
                    help="scene pool the resets draw from: a directory with index.json or an index file of (scene, "
                         "target) pairs, e.g. assets/scenes/pool/procedural/occluded.json (default: the env's)")
    ap.add_argument("--num-initial-views", type=int, default=None,
                    help=f"fixed initial views, 1 or 2 (default {d.num_initial_views})")
    ap.add_argument("--initial-eye", type=float, nargs=3, action="append", default=None, metavar=("X", "Y", "Z"),
                    help="where a fixed initial view is taken from, once per initial view (a protocol's [env] "
                         "initial_eyes, e.g. sideview's 0.25 -0.4 0.15; default: the paper's)")
    ap.add_argument("--view-budget", type=int, default=None, help=f"views the agent chooses (default {d.view_budget})")
    ap.add_argument("--n-steps", type=int, default=None, help=f"rollout steps per worker (default {d.n_steps})")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    run = Path(a.out)
    base = RLTrainConfig.from_dict(json.loads((run / "config.json").read_text())) if (run / "config.json").exists() else d
    given = {"env": a.env, "steps": a.steps, "workers": a.workers, "seed": a.seed, "grasp_policy": a.grasp_policy,
             "num_objects": a.num_objects, "n_steps": a.n_steps, "scene_pool": a.scene_pool,
             "num_initial_views": a.num_initial_views, "view_budget": a.view_budget,
             "initial_eyes": None if a.initial_eye is None else tuple(tuple(e) for e in a.initial_eye)}
    try:
        cfg = dataclasses.replace(base, **{k: v for k, v in given.items() if v is not None})
        summary = train(cfg, run, progress=not a.no_progress)
    except ValueError as e:
        print(f"activegrasp train rl: {e}", file=sys.stderr)
        return 2
    print(json.dumps(summary))
    from .curve import plot

    print(f"learning curve: {plot(run)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
