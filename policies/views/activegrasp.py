"""The ActiveGrasp view selector (paper Sec. 3.2): the candidate that most reduces the uncertainty of the
calibrated grasp distribution, through the Gaussian approximation of the map posterior.

Per decision: the episode's Gaussian map is updated with the new views (:class:`.episode_map.MapSelector`);
512 grasps are sampled from the calibrated energy model on the map's grasp points; grad_eta, the gradient of
the grasp entropy w.r.t. the map's means, comes from the two half batches' backward passes (with the
**corrected sign** of the paper's Eq. 10, :mod:`.grasp_entropy`); H_D and the candidates' Fishers of the means
come from the compiled kernels; then, as the authors' reference code computes it (:meth:`GainConfig.reference`),

    I(x) = 1/2 sum_j g2_j (1 / (H_D,j + lambda) - 1 / (H_D,j + H_x,j + lambda))    (:mod:`.grasp_information`)

over the means, g2_j the unbiased half-batch estimate of grad_eta_j^2 and lambda = 1e-4 the prior precision.
``activegrasp-eq9`` is the printed Eq. 9 (a lambda I term over every map parameter in the grasp Hessian), the
form the benchmark's ``activegrasp`` rows ran before version 0.2.0.

Example::

    import gymnasium as gym, activegrasp_env
    from policies.views import make_selector
    env = gym.make("ActiveGrasp-YCB-v0")
    obs, _ = env.reset(seed=0)
    sel = make_selector("activegrasp")
    sel.reset(seed=0)
    i = sel.select(obs)                 # the next view; sel.last_scores, sel.last_timings for plots
    obs, *_ = env.step((0, i))
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ..perception.gaussian_map.config import MapConfig
from ..perception.gaussian_map.points import has_foreground
from .base import available
from .episode_map import MapSelector, intrinsics_from_observation
from .grasp_information import GainConfig, activegrasp_scores


@dataclass(frozen=True)
class ActiveGraspConfig:
    """Settings of :class:`ActiveGraspSelector`."""

    map: MapConfig = field(default_factory=MapConfig)
    """The Gaussian map (its training and rendering backend)."""
    gain: GainConfig = field(default_factory=GainConfig.reference)
    """The gain: by default the authors' run form (:meth:`GainConfig.reference`: the Fisher of the means from RGB +
    depth, prior precision 1e-4, no lambda I term, unbiased half-batch grad_eta^2, 512 grasps); ``GainConfig()``
    is the printed Eq. 9 (``activegrasp-eq9``)."""
    checkpoint: str | None = None
    """The grasp model's checkpoint. None: the model of the grasp policy it is paired with
    (:meth:`ActiveGraspSelector.use_grasp_policy`; the benchmark pairs them), and until then, or with a grasp policy
    that has no energy model, the shipped ``assets/models/ebm.pt`` (grasp model v1). A path pins the file
    whatever the grasp policy."""
    threads: int | None = None
    """torch CPU threads during a decision (None: leave torch's setting)."""


class ActiveGraspSelector(MapSelector):
    """Information gain of the calibrated grasp distribution (paper Eq. 8-10, sign corrected), in the form the
    authors ran (:meth:`GainConfig.reference`); ``last_info["half_cosine"]`` reports the gradient's noise."""

    name = "activegrasp"

    def __init__(self, config: ActiveGraspConfig | None = None, model=None, **overrides):
        """``ActiveGraspSelector()``, with keyword overrides of :class:`ActiveGraspConfig` fields, or a ready
        ``model`` (a :class:`~policies.grasping.ebm.model.GraspEnergyModel`)."""
        base = config if config is not None else ActiveGraspConfig()
        self.config = dataclasses.replace(base, **overrides) if overrides else base
        super().__init__(self.config.map)
        self._pinned = model is not None or self.config.checkpoint is not None
        if model is None:
            from ..grasping.ebm.checkpoint import file_sha256
            from ..grasping.ebm.policy import DEFAULT_CHECKPOINT, load_model

            path = self.config.checkpoint or DEFAULT_CHECKPOINT
            model = load_model(path)
            self.model_sha256 = file_sha256(path)
        self.model = model
        self.last_info: dict = {}
        """eta and the mean p_S of the sampled grasps at the last decision; with the ``"split"`` gradient estimate
        also ``half_cosine``, the cosine between the two half batches' gradients (1: no sampling noise)."""
        self._decision = 0

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._decision = 0

    def use_grasp_policy(self, policy) -> bool:
        """Score with ``policy``'s energy model, so the gain is the uncertainty of the grasps that policy would
        execute (the paper's single calibrated model): ``activegrasp+ebm-v2-centred`` computes its gain with grasp
        model v2. Not when a checkpoint or model was given, nor for a policy without an energy model (antipodal):
        then the selector keeps its own. Returns whether it took the policy's model."""
        from ..grasping.ebm.model import GraspEnergyModel

        model = getattr(policy, "model", None)
        if self._pinned or not isinstance(model, GraspEnergyModel):
            return False
        self.model = model
        self.model_sha256 = getattr(policy, "checkpoint_sha256", None)
        return True

    def score(self, observation: dict) -> np.ndarray:
        """I(x) of every available candidate (NaN where masked); fills ``last_timings`` and ``last_info``."""
        mask = available(observation)
        t0 = time.perf_counter()
        self.update(observation)
        t1 = time.perf_counter()
        scores = np.full(mask.shape, np.nan)
        empty = len(self.mapper.map) == 0 or not self.mapper.taken_views
        if empty or not has_foreground(self.mapper.map, self.config.gain.points):
            # nothing to grasp in the map (the target unseen so far): no gain to compute, every view scores 0 and
            # the first available candidate (the view from highest above) is taken
            scores[mask] = 0.0
            self.last_info = {} if empty else {"target_unseen": True}
            self.last_timings = {"map_update": t1 - t0, "grasp_sampling": 0.0, "grad_eta": 0.0, "fisher": 0.0, "gain": 0.0}
            return scores
        old = torch.get_num_threads()
        if self.config.threads:
            torch.set_num_threads(self.config.threads)
        try:
            poses = np.asarray(observation["candidate_poses"], dtype=np.float64)[mask]
            gain, info = activegrasp_scores(self.model, self.mapper.map, self.mapper.taken_views, poses,
                                            intrinsics_from_observation(observation), self.config.gain,
                                            seed=self._seed * 1000 + self._decision, render_cfg=self.config.map.render)
        finally:
            torch.set_num_threads(old)
        self._decision += 1
        scores[mask] = gain
        self.last_info = {k: info[k] for k in ("eta", "mean_p_success", "half_cosine") if k in info}
        self.last_timings = {"map_update": t1 - t0, **{k: info[k] for k in ("grasp_sampling", "grad_eta", "fisher", "gain")}}
        return scores


class ActiveGraspMeansSelector(ActiveGraspSelector):
    """ActiveGrasp with the lambda I term on the means only (``GainConfig(lambda_parameters=("means",))``), the
    parameters grad_eta lives on. **Not the paper's form** (its lambda I runs over every parameter): on our maps
    that form ranks candidates by the opacity logits' uncertainty alone, 99.8 % of the gain, so the grasp model
    has no say; in this variant the grasp term is a third of the best candidate's gain and the choice differs in
    7 of 8 decisions (``python -m experiments.gain_terms``, ``docs/view_selectors.md``)."""

    name = "activegrasp-means"

    def __init__(self, config: ActiveGraspConfig | None = None, model=None, **overrides):
        if config is None:
            config = ActiveGraspConfig(gain=GainConfig(lambda_parameters=("means",)))
        super().__init__(config, model, **overrides)


class ActiveGraspEq9Selector(ActiveGraspSelector):
    """ActiveGrasp as the paper prints Eq. 9 (``GainConfig()``): I(x) = 1/2 sum_j (grad_eta_j^2 + lambda)
    (1/H_D,j - 1/(H_D,j + H_x,j)) over **every** map parameter, lambda = 1e-4, the squared whole-batch gradient,
    the Fisher with the visibility mask. On our maps its lambda term (99.8 % opacity logits) decides the ranking
    and the grasp model has no say (``python -m experiments.gain_terms``). Kept so that finding, and the
    ``activegrasp`` rows recorded before version 0.2.0 (renamed ``activegrasp-eq9`` in the records), stay
    reproducible."""

    name = "activegrasp-eq9"

    def __init__(self, config: ActiveGraspConfig | None = None, model=None, **overrides):
        if config is None:
            config = ActiveGraspConfig(gain=GainConfig())
        super().__init__(config, model, **overrides)


def _pinned_to_v1(config: ActiveGraspConfig, overrides: dict) -> ActiveGraspConfig:
    from ..grasping.ebm.policy import DEFAULT_CHECKPOINT

    if overrides.get("checkpoint", config.checkpoint) is None:
        overrides.pop("checkpoint", None)
        config = dataclasses.replace(config, checkpoint=str(DEFAULT_CHECKPOINT))
    return config


class ActiveGraspV1ModelSelector(ActiveGraspSelector):
    """``activegrasp`` with its gain computed by grasp model v1 (``assets/models/ebm.pt``) whatever grasp policy
    executes the grasp. Before the gain followed the grasp policy (2026-12-24), ``activegrasp+ebm-v2-centred`` ran
    this (v1's gain, v2's grasps); those records are named ``activegrasp-v1model+ebm-v2-centred`` now, and this
    class reproduces them."""

    name = "activegrasp-v1model"

    def __init__(self, config: ActiveGraspConfig | None = None, model=None, **overrides):
        super().__init__(_pinned_to_v1(config or ActiveGraspConfig(), overrides), model, **overrides)


class ActiveGraspEq9V1ModelSelector(ActiveGraspSelector):
    """``activegrasp-eq9`` with its gain computed by grasp model v1 whatever the grasp policy (the records of
    ``activegrasp-eq9+ebm-v2-centred`` made before 2026-12-24, now named ``activegrasp-eq9-v1model+ebm-v2-centred``)."""

    name = "activegrasp-eq9-v1model"

    def __init__(self, config: ActiveGraspConfig | None = None, model=None, **overrides):
        base = config if config is not None else ActiveGraspConfig(gain=GainConfig())
        super().__init__(_pinned_to_v1(base, overrides), model, **overrides)
