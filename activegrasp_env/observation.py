"""The env's observation layout, and conversion back to :class:`RGBDView` objects for policies."""
from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .types import CameraIntrinsics, RGBDView


def observation_space(num_slots: int, height: int, width: int, num_candidates: int, view_budget: int, far: float) -> spaces.Dict:
    """The flat Dict observation space of the ActiveGrasp envs (fixed shapes; see the README table)."""
    v, k = num_slots, num_candidates
    return spaces.Dict(
        {
            "rgb": spaces.Box(0, 255, (v, height, width, 3), np.uint8),
            "depth": spaces.Box(0.0, far, (v, height, width), np.float32),
            "mask": spaces.Box(0, 1, (v, height, width), np.uint8),
            "view_valid": spaces.MultiBinary(v),
            "camera_poses": spaces.Box(-np.inf, np.inf, (v, 4, 4), np.float64),
            "intrinsics": spaces.Box(0.0, np.inf, (3, 3), np.float64),
            "candidate_poses": spaces.Box(-np.inf, np.inf, (k, 4, 4), np.float64),
            "candidate_mask": spaces.MultiBinary(k),
            "views_taken": spaces.Discrete(v + 1),
            "views_left": spaces.Discrete(view_budget + 1),
        }
    )


def views_from_observation(obs: dict) -> list[RGBDView]:
    """The views an observation holds, as RGBDView objects (depth 0 -> inf, mask -> bool)."""
    K = np.asarray(obs["intrinsics"], dtype=np.float64)
    h, w = obs["depth"].shape[1:3]
    k = CameraIntrinsics(int(w), int(h), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    out = []
    for i in np.nonzero(np.asarray(obs["view_valid"]))[0]:
        d = np.asarray(obs["depth"][i], dtype=np.float32).copy()
        d[d <= 0] = np.inf
        out.append(
            RGBDView(
                rgb=np.asarray(obs["rgb"][i]),
                depth=d,
                target_mask=np.asarray(obs["mask"][i]).astype(bool),
                pose=np.asarray(obs["camera_poses"][i], dtype=np.float64),
                intrinsics=k,
            )
        )
    return out
