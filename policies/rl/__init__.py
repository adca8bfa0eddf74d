"""Reinforcement-learning interfaces (stable-baselines3 / sb3-contrib) on top of the ActiveGrasp envs.

Importing this package does not import stable-baselines3: the wrapper only needs gymnasium.
"""
from .view_selection import ViewSelectionEnv, area_downsample, generate_scenes

__all__ = ["ViewSelectionEnv", "area_downsample", "generate_scenes"]
