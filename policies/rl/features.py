"""The feature extractor of the RL view-selection agent (stable-baselines3 ``BaseFeaturesExtractor``).

It reads the :class:`~policies.rl.view_selection.ViewSelectionEnv` observation in two branches:

* ``image`` (the views taken so far, stacked per slot: rgb, depth, mask) through a small CNN
  (3 strided convolutions, then a linear layer to ``cnn_dim`` features);
* the geometry (``candidate_positions``, ``candidate_mask``, ``view_positions``, ``view_valid`` and the
  one-hot ``views_left``) through an MLP to ``mlp_dim`` features.

Their concatenation (``cnn_dim + mlp_dim``) feeds MaskablePPO's policy and value heads. SB3 hands the image
channels-first and divided by 255 (it transposes channels-last image spaces itself).
"""
from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.preprocessing import get_flattened_obs_dim, is_image_space_channels_first
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

GEOMETRY_KEYS = ("candidate_positions", "candidate_mask", "view_positions", "view_valid", "views_left")


class ViewSelectionExtractor(BaseFeaturesExtractor):
    """CNN over the image stack + MLP over candidate/view geometry (see the module docstring)."""

    def __init__(self, observation_space: gym.spaces.Dict, cnn_dim: int = 128, mlp_dim: int = 128):
        keys = set(observation_space.spaces)
        missing = {"image", *GEOMETRY_KEYS} - keys
        if missing:
            raise ValueError(f"ViewSelectionExtractor needs a ViewSelectionEnv observation; missing keys {sorted(missing)}")
        super().__init__(observation_space, features_dim=cnn_dim + mlp_dim)
        shape = observation_space["image"].shape
        self.channels_first = is_image_space_channels_first(observation_space["image"])
        c = shape[0] if self.channels_first else shape[-1]
        self.cnn = nn.Sequential(
            nn.Conv2d(c, 32, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=2, padding=1), nn.ReLU(),
            nn.AdaptiveAvgPool2d(4), nn.Flatten(),
        )
        self.cnn_out = nn.Sequential(nn.Linear(64 * 16, cnn_dim), nn.ReLU())
        geo = sum(get_flattened_obs_dim(observation_space[k]) for k in GEOMETRY_KEYS)
        self.mlp = nn.Sequential(nn.Linear(geo, 256), nn.ReLU(), nn.Linear(256, mlp_dim), nn.ReLU())

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        img = obs["image"] if self.channels_first else obs["image"].permute(0, 3, 1, 2)
        geo = torch.cat([obs[k].reshape(obs[k].shape[0], -1).float() for k in GEOMETRY_KEYS], dim=1)
        return torch.cat([self.cnn_out(self.cnn(img.float())), self.mlp(geo)], dim=1)
