"""Policies and the perception they use. Observation-only: nothing under ``policies`` imports pybullet.

Subpackages are imported explicitly (e.g. ``from policies.gsmap import GaussianMap``); this module
stays light on purpose.
"""
