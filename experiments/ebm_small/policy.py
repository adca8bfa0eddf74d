"""The study's grasp policy by import path, so the benchmark runs it without a registry entry:

    activegrasp bench run --protocol paper100 --methods "random+experiments.ebm_small.policy:SmallCentred" \
        --out experiments/ebm_small/results --workers 2

``SmallCentred`` is ``ebm-v2-centred`` with the small network's exported file (``results/ebm_small.pt``)."""
from __future__ import annotations

from pathlib import Path

from policies.grasping.ebm.policy import EBMGraspPolicy

MODEL = Path(__file__).resolve().parent / "results" / "ebm_small.pt"
"""``activegrasp train export --run runs/ebm_small --out experiments/ebm_small/results/ebm_small.pt --temperature val-fit``."""


class SmallCentred(EBMGraspPolicy):
    """The small network's samples, centred like ``ebm-v2-centred``'s."""

    name = "ebm-small-centred"

    def __init__(self, **kwargs):
        kwargs.setdefault("checkpoint", MODEL)
        kwargs.setdefault("centring", True)
        super().__init__(**kwargs)
