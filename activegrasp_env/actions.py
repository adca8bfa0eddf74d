"""The env's actions: their space, and the one parser that turns what a user passes into a checked action.

``action_space = OneOf((Discrete(K), GraspRows(G)))``: ``(0, i)`` takes candidate view ``i``; ``(1, grasps)``
executes the first executable row of a ranked ``(G, 8)`` list ``[x y z qx qy qz qw width]``. A row of NaN is
padding (a policy with fewer than ``G`` grasps pads with NaN, as the shipped policies do). :class:`GraspRows`
contains exactly the arrays whose rows are each padding or finite within the bounds, so every grasp list a
policy may return is in the space, and every sample of the space is a grasp list the env accepts.

What the env also accepts, for convenience (and nothing else; the rest is a ValueError naming what was wrong
and what is allowed): a bare integer ``i`` for ``(0, i)``; fewer than ``G`` rows, or one ``(8,)`` row (padded
with NaN); the kind and the index as Python or NumPy integers, or 0-d / 1-element integer arrays. Never a
float, a bool or a string where an integer is meant, and never a row that mixes NaN and numbers.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from .types import GRASP_COLUMNS, grasp_array

VIEW, GRASP = 0, 1
GRASP_LOW = np.array([-1.0, -1.0, -0.1, -1.0, -1.0, -1.0, -1.0, 0.0])
"""Lower bounds of a grasp row: position (m, robot base frame), quaternion components, finger width (m)."""
GRASP_HIGH = np.array([1.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.08])
"""Upper bounds of a grasp row (x reaches 1.5 m; the Panda's fingers open to 0.08 m)."""
ACTION_HELP = ("use (0, view_index) for a view, or (1, grasps) with grasps a (N, 8) array of rows "
               "[x, y, z, qx, qy, qz, qw, width], NaN rows as padding")


class GraspRows(spaces.Box):
    """A ranked list of ``max_grasps`` grasp rows, each either within ``[GRASP_LOW, GRASP_HIGH]`` or all NaN
    (padding). ``sample()`` draws a number of real rows in ``[0, max_grasps]`` (0: the no-grasp action, which
    ends the episode as Invalid), uniform within the bounds, and pads the rest."""

    def __init__(self, max_grasps: int, seed: int | np.random.Generator | None = None):
        self.max_grasps = int(max_grasps)
        super().__init__(np.tile(GRASP_LOW, (self.max_grasps, 1)), np.tile(GRASP_HIGH, (self.max_grasps, 1)),
                         dtype=np.float64, seed=seed)

    def contains(self, x: Any) -> bool:
        try:
            a = np.asarray(x)
        except Exception:
            return False
        if a.shape != self.shape or not np.issubdtype(a.dtype, np.floating):
            return False
        a = a.astype(np.float64, copy=False)
        pad = np.isnan(a).all(axis=1)
        real = a[~pad]
        return bool(np.isfinite(real).all() and (real >= self.low[~pad]).all() and (real <= self.high[~pad]).all())

    def sample(self, mask: Any = None, probability: Any = None) -> np.ndarray:
        if mask is not None or probability is not None:
            raise ValueError("GraspRows.sample takes no mask or probability")
        rows = super().sample()
        n = int(self.np_random.integers(0, self.max_grasps + 1))
        rows[n:] = np.nan
        return rows

    def __repr__(self) -> str:
        return f"GraspRows({self.max_grasps}, 8)"

    def __eq__(self, other: Any) -> bool:
        return isinstance(other, GraspRows) and other.max_grasps == self.max_grasps


def action_space(num_candidates: int, max_grasps: int) -> spaces.OneOf:
    """``OneOf((Discrete(num_candidates), GraspRows(max_grasps)))``."""
    return spaces.OneOf((spaces.Discrete(int(num_candidates)), GraspRows(max_grasps)))


def as_integer(value: Any, what: str) -> int:
    """``value`` as an int if it is one: a Python or NumPy integer, or a 0-d / 1-element integer array.
    Bools, floats (even 1.0), strings and None are refused with a ValueError naming ``what``."""
    v = value
    if isinstance(v, (list, tuple)) and len(v) == 1:
        v = v[0]
    if isinstance(v, np.ndarray) and v.size == 1 and np.issubdtype(v.dtype, np.integer):
        v = v.reshape(()).item()
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise ValueError(f"{what} must be an integer (Python or NumPy int, or a 1-element integer array), got "
                         f"{value!r} ({type(value).__name__})")
    return int(v)


def parse_action(action: Any, num_candidates: int, max_grasps: int) -> tuple[int, Any]:
    """``(VIEW, index)`` or ``(GRASP, (N, 8) float64 rows)`` from an action, or a ValueError saying why not."""
    if isinstance(action, tuple):
        if len(action) != 2:
            raise ValueError(f"an action tuple is (kind, value) with 2 entries, got {len(action)}: {ACTION_HELP}")
        kind = as_integer(action[0], "the action kind (0: view, 1: grasp)")
        if kind == VIEW:
            return VIEW, view_index(action[1], num_candidates)
        if kind == GRASP:
            return GRASP, grasp_rows(action[1], max_grasps)
        raise ValueError(f"the action kind must be 0 (view) or 1 (grasp), got {kind}")
    if isinstance(action, (int, np.integer)) and not isinstance(action, (bool, np.bool_)):
        return VIEW, view_index(action, num_candidates)
    if isinstance(action, np.ndarray) and action.ndim == 0 and np.issubdtype(action.dtype, np.integer):
        return VIEW, view_index(action, num_candidates)
    if isinstance(action, (np.ndarray, list)):
        try:
            ndim = np.ndim(action)
        except ValueError:  # ragged: grasp_rows says so
            ndim = None
        if ndim == 1 and len(action) < len(GRASP_COLUMNS):
            raise ValueError(f"a bare array or list is a grasp list of shape (N, 8), got {action!r}; for a view pass "
                             f"the index itself or (0, index): {ACTION_HELP}")
        return GRASP, grasp_rows(action, max_grasps)
    raise ValueError(f"unsupported action {action!r} ({type(action).__name__}): {ACTION_HELP}")


def view_index(value: Any, num_candidates: int) -> int:
    """A candidate index in ``[0, num_candidates - 1]``."""
    i = as_integer(value, f"the view index (an integer in [0, {num_candidates - 1}])")
    if not 0 <= i < num_candidates:
        raise ValueError(f"view index {i} out of range: valid indices are [0, {num_candidates - 1}]")
    return i


def grasp_rows(value: Any, max_grasps: int) -> np.ndarray:
    """(N <= max_grasps, 8) float64 rows, each all NaN (padding) or finite within the bounds.

    The one check of the env's grasp action: the world executes the rows it returns without checking their
    form again (:meth:`World.execute_grasp_rows <activegrasp_env.world.World.execute_grasp_rows>`)."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise ValueError(f"grasps must be a numeric (N, 8) array, got {type(value).__name__}: {ACTION_HELP}")
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"grasps must be a numeric (N, 8) array of equal-length rows ({e}): {ACTION_HELP}") from None
    a = grasp_array(a)  # the shape: (8,) or (N, 8)
    if a.shape[0] > max_grasps:
        raise ValueError(f"grasps has {a.shape[0]} rows but max_grasps={max_grasps} (the action space's grasp rows are "
                         f"({max_grasps}, 8)): pass at most {max_grasps} ranked rows, or make the env with "
                         f"max_grasps={a.shape[0]}")
    pad = np.isnan(a).all(axis=1)
    for i in np.flatnonzero(~pad):
        row = a[i]
        if not np.isfinite(row).all():
            raise ValueError(f"grasp row {i} mixes NaN/inf with numbers: {row.tolist()}; a row is either finite or "
                             "all NaN (padding)")
        bad = np.flatnonzero((row < GRASP_LOW) | (row > GRASP_HIGH))
        if len(bad):
            j = int(bad[0])
            raise ValueError(f"grasp row {i}: {GRASP_COLUMNS[j]} = {row[j]:.4g} is outside [{GRASP_LOW[j]}, "
                             f"{GRASP_HIGH[j]}] (the action space's bounds)")
    return a
