"""A trained RL agent (``activegrasp train rl``) as a view selector: ``make_selector("rl:runs/my_run")``.

The benchmark runs it like any other selector, by name: ``activegrasp bench run --methods rl:runs/my_run+ebm``;
``rl:rl_main`` is the agent the project ships (``assets/models/rl_main``). The path is a run directory (or its
``agent.zip``) or a shipped agent's name; the agent is rebuilt from ``agent.json`` (what it was
trained on) and the tensors of ``agent.zip`` (read with ``weights_only=True``; the zip's pickled Python
objects are never loaded). Each decision encodes the env observation exactly as the training wrapper did
(:class:`~policies.rl.view_selection.ObservationEncoder`, centred on the observation's ``candidate_centre`` as
in training) and takes the candidate with
the highest masked policy logit: the agent's deterministic action, restricted to views (the benchmark's
protocols always spend the whole view budget, as the agent was trained to).

A protocol with fewer view slots than the agent was trained with (``oneview`` and ``occluded``: 1 initial + 1
chosen view, against the shipped agent's 2 + 2) is run by padding the observation with empty slots at the end
(:func:`~policies.rl.view_selection.pad_view_slots`; an unused slot is all zero in training too). The agent
never saw a first decision with one initial view, so such a row measures it out of its training distribution:
the selector warns once and says so in ``last_info["padded_slots"]``. More slots, a larger view budget or
another number of candidates than in training are errors.

Example::

    import gymnasium as gym, activegrasp_env
    from policies.views import make_selector
    sel = make_selector("rl:rl_main")          # the shipped agent; or a run directory
    env = gym.make("ActiveGrasp-Procedural-v0")
    obs, _ = env.reset(seed=0)
    sel.reset(seed=0)
    obs, *_ = env.step((0, sel.select(obs)))      # sel.last_scores: the policy's logits per candidate
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .base import ViewSelector, available

PREFIX = "rl:"
"""Selector names ``rl:<run dir or agent.zip>`` load a trained agent."""


SHIPPED_AGENT = "rl_main"
"""The agent the project ships (``assets/models/rl_main``): ``rl:rl_main``."""
MOVED_AGENTS = {"results/rl_main": SHIPPED_AGENT}
"""Deprecated in 0.2 (removed in 0.3): run directories that moved into the shipped assets."""


def resolve_agent(path: str | Path) -> Path:
    """The run directory (or zip) that ``rl:<path>`` names: the path itself when it exists, else a shipped agent
    of that name (``assets/models/<name>``); the old ``results/rl_main`` maps to the shipped agent, with a
    DeprecationWarning."""
    import warnings

    from activegrasp_assets import asset_path

    p = Path(path).expanduser()
    if p.exists():
        return p
    key = Path(path).as_posix().rstrip("/")
    if key in MOVED_AGENTS:
        warnings.warn(f"rl:{key} is deprecated: the shipped agent moved to assets/models; name it "
                      f"rl:{MOVED_AGENTS[key]}", DeprecationWarning, stacklevel=3)
        return asset_path("models", MOVED_AGENTS[key])
    shipped = asset_path("models", key)
    return shipped if key and "/" not in key and shipped.is_dir() else p


def agent_paths(path: str | Path) -> tuple[Path, Path]:
    """(agent.zip, agent.json) of a run directory, a zip path or a shipped agent's name (:func:`resolve_agent`);
    FileNotFoundError naming what is missing."""
    p = resolve_agent(path)
    zip_path = p / "agent.zip" if p.is_dir() else p
    meta = zip_path.with_suffix(".json")
    for f in (zip_path, meta):
        if not f.is_file():
            raise FileNotFoundError(f"RL agent {str(path)!r}: {f} not found (expected a run directory of "
                                    "'activegrasp train rl', holding agent.zip and agent.json)")
    return zip_path, meta


class RLViewSelector(ViewSelector):
    """The deterministic view choice of a MaskablePPO agent trained by ``activegrasp train rl``."""

    name = "rl"

    def __init__(self, path: str | Path):
        super().__init__()
        import torch
        from sb3_contrib.common.maskable.policies import MaskableMultiInputActorCriticPolicy
        from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
        from stable_baselines3.common.save_util import load_from_zip_file
        from stable_baselines3.common.vec_env import VecTransposeImage

        from ..rl.features import ViewSelectionExtractor
        from ..rl.training import AGENT_FORMAT, RLTrainConfig
        from ..rl.view_selection import ObservationEncoder, observation_space

        zip_path, meta_path = agent_paths(path)
        try:
            meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{meta_path}: not valid JSON ({e})") from None
        if meta.get("format") != AGENT_FORMAT:
            raise ValueError(f"{meta_path}: format {meta.get('format')!r}, expected {AGENT_FORMAT!r}")
        cfg = RLTrainConfig.from_dict(meta["config"])
        self.path, self.config, self.meta = zip_path, cfg, meta
        self.num_candidates, self.num_slots = int(meta["num_candidates"]), int(meta["num_slots"])
        space = observation_space(self.num_candidates, self.num_slots, cfg.view_budget, cfg.image_size, meta["channels"])
        if is_image_space(space["image"]) and not is_image_space_channels_first(space["image"]):
            space["image"] = VecTransposeImage.transpose_space(space["image"])  # what SB3 trained the policy on
        import gymnasium as gym

        self.policy = MaskableMultiInputActorCriticPolicy(
            space, gym.spaces.Discrete(self.num_candidates + 1), lambda _: 0.0,
            net_arch=list(cfg.net_arch), features_extractor_class=ViewSelectionExtractor,
            features_extractor_kwargs=dict(cnn_dim=cfg.cnn_dim, mlp_dim=cfg.mlp_dim),
        )
        try:
            _, params, _ = load_from_zip_file(zip_path, load_data=False, device="cpu")
            self.policy.load_state_dict(params["policy"])
        except Exception as e:  # a corrupt zip or other network sizes
            raise ValueError(f"{zip_path}: could not load the agent's policy ({type(e).__name__}: {e})") from e
        self.policy.set_training_mode(False)
        self._torch = torch
        self.encoder = ObservationEncoder(self.num_slots, cfg.image_size, meta["channels"], tuple(meta["depth_range"]))
        self._started = False
        self._warned = False
        self.last_info: dict = {}
        """``padded_slots``: empty view slots added to the last observation (0 on the protocols it was trained on)."""

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._started = False
        self.last_info = {}

    def score(self, observation: dict) -> np.ndarray:
        """The policy's logits of the K candidate views (the grasp action is masked out)."""
        mask = available(observation)
        if len(mask) != self.num_candidates:
            raise ValueError(f"the observation has {len(mask)} candidates; the agent {self.path} was trained with "
                             f"{self.num_candidates}")
        views_left = int(observation["views_left"])
        if views_left > self.config.view_budget:
            raise ValueError(f"{views_left} views left, but the agent {self.path} was trained with a view budget of "
                             f"{self.config.view_budget}: run it on a protocol with that budget")
        slots = len(observation["view_valid"])
        if slots > self.num_slots:
            raise ValueError(f"the observation has {slots} view slots, but the agent {self.path} was trained with "
                             f"{self.num_slots} (initial views + view budget): run it on a protocol with at most that many")
        if slots < self.num_slots:
            from ..rl.view_selection import pad_view_slots

            if not self._warned:
                import warnings

                warnings.warn(f"RL agent {self.path}: the observation has {slots} view slots, the agent was trained "
                              f"with {self.num_slots}; padding with empty slots (out of its training distribution)",
                              RuntimeWarning, stacklevel=2)
                self._warned = True
            observation = pad_view_slots(observation, self.num_slots)
        self.last_info["padded_slots"] = self.num_slots - slots
        if not self._started:
            self.encoder.reset(observation["candidate_centre"])
            self._started = True
        obs = self.encoder.encode(observation)
        with self._torch.no_grad():
            obs_t, _ = self.policy.obs_to_tensor(obs)
            dist = self.policy.get_distribution(obs_t, action_masks=np.append(mask, False)[None])
            logits = dist.distribution.logits[0, : self.num_candidates].double().numpy()
        return np.where(mask, logits, np.nan)
