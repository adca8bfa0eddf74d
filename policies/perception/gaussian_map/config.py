"""Configuration dataclasses of the Gaussian map: rendering, training, Fisher information, points.

Every field is documented where it is declared. See ``docs/gaussian_map.md`` for the measured figures
and how the defaults were chosen (ranking fidelity for the Fisher resolutions, time per view for training).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from activegrasp_env import point_sets


@dataclass(frozen=True)
class RenderConfig:
    """How Gaussians are projected and composited."""

    near: float = 0.02
    """Gaussians whose camera-frame depth z is below this (metres) are culled."""
    dilation_px2: float = 0.3
    """Low-pass filter added to the 2D variance (pixels^2), as in 3DGS, so sub-pixel Gaussians stay visible."""
    alpha_max: float = 0.99
    """Per-pair alpha is capped at this value (keeps 1 - alpha away from 0)."""
    alpha_min: float = 1.0 / 255.0
    """Pairs with alpha below this are skipped (contribute nothing and get no gradient)."""
    transmittance_min: float = 1e-4
    """Early termination: a Gaussian whose inclusion would drop transmittance below this is not composited,
    nor is anything behind it (the rule of the 3DGS CUDA rasteriser)."""
    max_pairs_per_chunk: int = 2_000_000
    """Memory bound of the torch backend: (pixel, Gaussian) pairs are processed in chunks of image rows holding
    at most about this many pairs (a chunk holds at least one row). The numba backend needs no chunking."""
    backend: str = "numba"
    """"numba": the compiled CPU kernels of ``raster_numba.py`` (forward, backward, Fisher; all cores); "torch": the
    pure-PyTorch reference implementation of ``render_torch.py`` / ``fisher.py`` (same definition; the tests compare
    them). ``backend.render`` and ``fisher.fisher_diagonal`` dispatch on it."""
    kernel_threads: int = 0
    """Threads of the numba kernels (0: all cores, numba's default). Results do not depend on it (bitwise)."""

    def __post_init__(self) -> None:
        if self.backend not in ("numba", "torch"):
            raise ValueError(f"backend must be 'numba' or 'torch', got {self.backend!r}")


@dataclass(frozen=True)
class TrainConfig:
    """How the map is initialised from views and optimised after every added view."""

    train_width: int = 128
    """Views are resampled (nearest pixel centre) to this width for training; height keeps the aspect ratio."""
    init_stride: int = 3
    """Pixel stride (at training resolution) when unprojecting background pixels into new Gaussians."""
    target_init_stride: int = 1
    """Pixel stride for target-mask pixels (denser, so the target gets more Gaussians)."""
    init_opacity: float = 0.95
    """Opacity of newly created Gaussians."""
    init_scale_factor: float = 0.6
    """New Gaussian scale = factor * stride * depth / f, i.e. a fraction of the unprojected pixel spacing."""
    semantic_init_logit: float = 3.0
    """Initial semantic logit magnitude: +3 on target pixels, -3 elsewhere. Must be finite (see gaussians.py)."""
    new_view_alpha_threshold: float = 0.5
    """On views after the first, pixels whose rendered accumulated alpha is below this get new Gaussians."""
    new_view_depth_margin: float = 0.02
    """... as do pixels whose observed depth is in front of the rendered depth by more than this (metres)."""
    steps_per_view: int = 60
    """Optimisation steps after each added view (the paper used 1000 on a GPU). 60 with the compiled kernel keeps
    a map update within the 2 s per-view goal with margin for load; 80 steps bought only PSNR (+0.3-0.6 dB) and
    made the held-out target depth no better (figures: docs/gaussian_map.md, ``python -m benchmarks.map_speed``)."""
    new_view_probability: float = 0.5
    """Probability that a step trains on the newest view (otherwise a uniformly drawn earlier/any view)."""
    lr_means: float = 5e-4
    """Adam learning rate of the means (metres)."""
    lr_log_scales: float = 1e-2
    """Adam learning rate of the log scales."""
    lr_opacity: float = 5e-2
    """Adam learning rate of the opacity logits."""
    lr_sh0: float = 2e-2
    """Adam learning rate of the degree-0 SH colour coefficients."""
    lr_semantic: float = 5e-2
    """Adam learning rate of the semantic logits."""
    adam_betas: tuple[float, float] = (0.9, 0.999)
    """Adam beta1, beta2."""
    adam_eps: float = 1e-15
    """Adam epsilon (3DGS uses 1e-15)."""
    w_rgb: float = 1.0
    """Weight of the photometric L1 term (on pixels with finite observed depth)."""
    w_ssim: float = 0.0
    """Weight of the (1 - SSIM) term; 0 disables it (it is the costliest term on CPU)."""
    w_depth: float = 50.0
    """Weight of the depth L1 term (metres; on pixels with finite observed depth)."""
    w_semantic: float = 0.2
    """Weight of the semantic BCE between rendered target probability and the target mask."""
    w_alpha: float = 0.5
    """Weight of the L1 between accumulated alpha and 1 (finite depth) / 0 (inf depth)."""
    densify_every: int = 30
    """Densify and prune every this many optimisation steps (counted over the map's lifetime)."""
    densify_fraction: float = 0.05
    """At each densification, the Gaussians with the largest mean-gradient norms (this fraction) are cloned or split."""
    split_scale: float = 0.008
    """Densified Gaussians larger than this (metres) are split in two (scale / 1.6); smaller ones are cloned."""
    prune_opacity: float = 0.03
    """Gaussians with opacity below this are pruned."""
    prune_scale: float = 0.05
    """Gaussians with scale above this (metres) are pruned."""
    max_gaussians: int = 5000
    """Hard cap on the number of Gaussians (new-view initialisation and densification respect it)."""
    seed: int = 0
    """Seed of the map's own random generator (view sampling, splitting)."""
    num_threads: int = 1
    """torch threads used during updates (restored afterwards). 1 by default: more threads made updates much
    slower whenever another process was busy (OpenMP spin-waiting) and gained little on an idle machine
    (figures: docs/gaussian_map.md). Results were bitwise identical for 1 and 2 threads in our runs."""
    deterministic: bool = True
    """Run updates under ``torch.use_deterministic_algorithms(True)`` (restored afterwards)."""


@dataclass(frozen=True)
class FisherConfig:
    """Which rendered channels and parameters enter the diagonal Fisher information, and at what resolution.

    The defaults are the ActiveGrasp preset (``FisherConfig.activegrasp()``); ``FisherConfig.fisherrf()`` is the
    FisherRF paper's choice. The resolutions were chosen by ranking fidelity (docs/gaussian_map.md): with
    96 px candidates and H_D at 128 px, the information-gain ranking of 128 candidates agrees with the
    all-128 px reference on 5 real fixed YCB scenes (Spearman >= 0.987; the same best view on 4 of 5 for the
    FisherRF score, the 5th a tie, and on 5 of 5 for the grasp-weighted score); 64 px was not faithful.
    """

    candidate_width: int = 96
    """Candidate views are rendered at this width (height keeps the aspect ratio) for the Fisher."""
    precision_width: int = 128
    """The taken views are rendered at this width for H_D (128 = the default training width, i.e. the data the
    map was fit to). Only a few views enter H_D, so a fine resolution costs little, and it keeps the set of
    Gaussians that the taken views constrain independent of the candidate resolution."""
    w_rgb: float = 1.0
    """Weight of each colour channel's squared Jacobian."""
    w_depth: float = 1.0
    """Weight of the depth channel's squared Jacobian (depth in metres)."""
    w_semantic: float = 0.0
    """Weight of the semantic-probability channel (0 leaves it out)."""
    all_params: bool = True
    """If True, the Fisher of every parameter (means, log-scales, opacity logits, SH colour, semantic logits; the
    map has no rotations); if False, the means only."""
    prior_precision: float = 1e-6
    """lambda of the training-view precision H_D = sum_views diag(J^T J) + lambda * I (every parameter)."""
    min_visibility: float = 0.5
    """Gaussians whose composited weight summed over the taken views' pixels (at ``precision_width``) is below
    this (pixels) are *unconstrained* (never rendered, culled, or hidden by early termination in every taken
    view): ``information_gain`` leaves them out of the score instead of letting F / lambda dominate it. 0 keeps
    them (pure prior)."""
    num_threads: int = 1
    """torch threads used while computing the Fisher (restored afterwards; see TrainConfig.num_threads)."""

    @staticmethod
    def fisherrf(**overrides) -> "FisherConfig":
        """FisherRF's own choice: RGB only, every parameter but rotation (none here), lambda = 1e-6."""
        return FisherConfig(**{**dict(w_rgb=1.0, w_depth=0.0, w_semantic=0.0, all_params=True, prior_precision=1e-6),
                               **overrides})

    @staticmethod
    def activegrasp(**overrides) -> "FisherConfig":
        """ActiveGrasp: RGB and depth, lambda I over every parameter (the paper's I(x)); the defaults."""
        return FisherConfig(**{**dict(w_rgb=1.0, w_depth=1.0, w_semantic=0.0, all_params=True, prior_precision=1e-6),
                               **overrides})


@dataclass(frozen=True)
class PointsConfig:
    """How foreground / background point sets for the grasp model are drawn from the map."""

    semantic_threshold: float = 0.5
    """Foreground Gaussians have target probability above this."""
    min_opacity: float = 0.3
    """Only Gaussians with opacity above this are used."""
    dbscan_eps: float | None = None
    """DBSCAN neighbourhood radius (metres). None (default): density-aware, ``dbscan_eps_factor`` x the median
    distance of the foreground Gaussians to their ``dbscan_min_samples``-th nearest neighbour, clipped to
    [``dbscan_eps_min``, ``dbscan_eps_max``]. (A fixed 1 cm with min_samples 50, the paper's setting for its
    much denser GPU maps, found no cluster on any real map here and fell back to keeping 58-73 % of the
    target.)"""
    dbscan_min_samples: int = 10
    """DBSCAN core-point neighbour count (also the k of the density estimate)."""
    dbscan_eps_factor: float = 2.0
    """Density-aware eps = this x the median k-th-neighbour distance (on real maps: eps ~ 16-22 mm, keeping
    98-100 % of the foreground Gaussians in the selected cluster on 10 maps of 5 fixed YCB scenes)."""
    dbscan_eps_min: float = 0.002
    """Lower clip of the density-aware eps (metres)."""
    dbscan_eps_max: float = 0.03
    """Upper clip of the density-aware eps (metres): a sparse map never merges objects several cm apart."""
    min_cluster_fraction: float = 0.5
    """Fallback: if the largest cluster holds less than this fraction of the foreground Gaussians (or there is
    no cluster), min_samples is halved (down to 3) and DBSCAN rerun; every relaxation is reported."""
    background_radius: float = point_sets.BACKGROUND_RADIUS
    """Background Gaussians are taken within this radius (metres) of the foreground centre."""
    num_points: int = point_sets.NUM_POINTS
    """Each set is down-sampled to this many points by farthest point sampling."""


@dataclass(frozen=True)
class MapConfig:
    """All settings of the Gaussian map."""

    render: RenderConfig = field(default_factory=RenderConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    fisher: FisherConfig = field(default_factory=FisherConfig)
    points: PointsConfig = field(default_factory=PointsConfig)
