"""Policies and the perception they use. Observation-only: nothing under ``policies`` imports pybullet.

Subpackages are imported explicitly (e.g. ``from policies.perception.gaussian_map import GaussianMap``); this module
stays light on purpose.
"""
