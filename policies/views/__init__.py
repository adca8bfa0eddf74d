"""View selectors: given an observation, the index of the next view among the available candidates."""
from .base import NoCandidateError, ViewSelector, available
from .random import RandomViewSelector

__all__ = ["NoCandidateError", "RandomViewSelector", "ViewSelector", "available"]
