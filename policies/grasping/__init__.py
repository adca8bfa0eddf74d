"""Grasp policies: observations (RGB-D views) in, ranked (N, 8) grasp arrays out. No simulator imports."""
from .antipodal import AntipodalConfig, AntipodalGraspPolicy
from .base import GRASP_ROW, GraspPolicy, empty_grasps

__all__ = ["AntipodalConfig", "AntipodalGraspPolicy", "GRASP_ROW", "GraspPolicy", "empty_grasps"]
