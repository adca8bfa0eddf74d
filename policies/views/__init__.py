"""View selectors: given an observation, the index of the next view among the available candidates."""
from .base import NoCandidateError, ViewSelector, available
from .random import RandomViewSelector
from .registry import (SelectorNotFoundError, available_selectors, make_selector, register_selector, selector_class,
                       unregister_selector)

__all__ = ["NoCandidateError", "RandomViewSelector", "SelectorNotFoundError", "ViewSelector", "available",
           "available_selectors", "make_selector", "register_selector", "selector_class", "unregister_selector"]
