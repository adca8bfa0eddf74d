"""Shared fixtures. A suite where nothing passed (all skipped, or none collected) fails on purpose."""
from __future__ import annotations

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    # Each pytest-xdist process gets one core's worth of threads (``make test`` runs two on two cores), so
    # torch, OpenMP and numba do not oversubscribe the machine. Set before any of them is imported.
    for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import numpy as np
import pytest

LONGEST_FIRST = ("test_rl_training.py", "test_antipodal.py", "test_view_selectors_gain.py", "test_env.py",
                 "test_runner.py", "test_grasp_planning.py", "test_rl_wrapper.py")
"""Modules that take longest, run first: pytest-xdist (``--dist loadscope``) hands out modules in collection
order, so the long ones start at once on both processes instead of ending the run on one of them."""


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order


def pytest_configure(config):
    """In CI the YCB data must be there: tests that need it must run, not skip."""
    if os.environ.get("CI"):
        d = os.environ.get("ACTIVEGRASP_YCB_DIR", "")
        if not d or not os.path.isdir(d):
            raise pytest.UsageError(f"CI run without YCB data: ACTIVEGRASP_YCB_DIR={d!r} is not a directory")


def pytest_sessionfinish(session, exitstatus):
    """Turn 'no test passed' into a failure, so a skipped or empty suite can never look green. With pytest-xdist
    the controller, which sees every worker's reports, decides; a worker may have run only skipped tests."""
    if hasattr(session.config, "workerinput") or session.config.option.collectonly:
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is None:
        return
    passed = len(reporter.stats.get("passed", []))
    if passed == 0 and exitstatus in (0, 5):
        reporter.write_line("ERROR: no test passed (all skipped or none collected): failing the run", red=True)
        session.exitstatus = 1


@pytest.fixture(scope="session")
def ycb_dir() -> str:
    """The YCB directory from $ACTIVEGRASP_YCB_DIR; skip locally when unset, fail in CI."""
    d = os.environ.get("ACTIVEGRASP_YCB_DIR")
    if not d:
        if os.environ.get("CI"):
            pytest.fail("ACTIVEGRASP_YCB_DIR must be set in CI (.ci/run points it at ../shared/ycb)")
        pytest.skip("ACTIVEGRASP_YCB_DIR is not set")
    return d


@pytest.fixture(scope="session")
def ycb_world(ycb_dir):
    """One arm world with YCB objects, shared by tests that reload their own scenes."""
    from activegrasp_env.config import WorldConfig
    from activegrasp_env.world import World

    w = World(WorldConfig(object_set="ycb", object_set_kwargs={"root": ycb_dir}))
    yield w
    w.close()


def top_down_grasp(world, dz: float = 0.02, wide: bool = False):
    """A scripted top-down grasp of the target, closing across its narrowest (or widest) horizontal axis.

    The axis is found from the target's points seen by a camera straight above it (observations only).
    """
    from activegrasp_env.geometry import look_at, matrix_to_quat
    from activegrasp_env.types import Grasp

    c = world.target_position()
    view = world.render(look_at(c + np.array([0.0, 0.0, 0.45]), c, up=(1.0, 0.0, 0.0)))
    pts = view.points_world(view.target_mask)
    xy = pts[:, :2] - pts[:, :2].mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov(xy.T))
    close = evecs[:, -1] if wide else evecs[:, 0]  # closing direction (grasp y axis)
    y = np.array([close[0], close[1], 0.0])
    z = np.array([0.0, 0.0, -1.0])
    x = np.cross(y, z)
    R = np.stack([x, y, z], axis=1)
    centre = np.array([*pts[:, :2].mean(axis=0), pts[:, 2].max() - dz])
    return Grasp(centre, matrix_to_quat(R), 0.08)
