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

SECONDS = {
    "test_view_table.py::test_a_table_trial_on_the_simulator_is_the_runners_own_continuation": 21,
    "test_doc_snippets.py::test_a_doc_example_runs_alone[docs/view_selectors.md:277]": 27,
    "test_view_table.py::test_a_killed_table_build_resumes_without_losing_or_repeating_a_trial": 31,
    "test_doc_snippets.py::test_a_doc_example_runs_alone[docs/ebm.md:37]": 33,
    "test_doc_snippets.py::test_a_doc_example_runs_alone[docs/rl.md:158]": 20,
    "test_rl_training.py::test_training_writes_checkpoints_logs_and_resumes": 39,
    "test_antipodal.py::test_ycb_clutter_success_rate": 174,
    "test_bad_input.py::test_the_grasp_space_holds_what_the_policies_return_and_only_valid_actions": 15,
    "test_rl_wrapper.py::test_maskable_ppo_trains": 10,
    "test_bad_input.py::test_fuzz_random_actions_and_resets[ActiveGrasp-YCB-v0]": 30,
    "test_grasp_planning.py::test_120_resets_with_egl_keep_memory_flat": 16,
    "test_view_selectors_gain.py::test_activegrasp_and_breyer_run_full_episodes_with_the_ebm_grasp_policy": 25,
    "test_doc_snippets.py::test_a_shell_example_runs_alone[docs/benchmark.md:11]": 22,
    "test_env.py::test_check_env_ycb_without_warnings": 24,
    "test_bad_input.py::test_checkers_accept_the_view_selection_env_built_every_way": 22,
    "test_env.py::test_random_agent_never_crashes": 15,
    "test_runner.py::test_quick_protocol_end_to_end": 20,
    "test_site.py::test_site_holds_the_reports_figures_and_the_thumbnails": 12,
    "test_site.py::test_the_page_in_headless_chromium": 7,
    "test_replay.py::test_replay_of_a_recorded_trial": 9,
    "test_runner.py::test_kill_minus_9_and_resume": 20,
    "test_bad_input.py::test_fuzz_random_actions_and_resets[ActiveGrasp-Procedural-v0]": 21,
    "test_wheel.py::test_wheel_installs_and_runs_outside_the_checkout": 19,
    "test_runner.py::test_ray_backend_on_a_local_instance": 21,
    "test_runner.py::test_one_and_two_workers_give_identical_records": 17,
    "test_grasp_planning.py::test_sweep_of_can_grasps_arm_gives_success_or_invalid_where_the_hand_succeeds": 15,
    "test_rl_training.py::test_trained_agent_runs_through_the_quick_protocol": 21,
    "test_antipodal.py::test_procedural_clutter_success_rate": 14,
    "test_world.py::test_same_seed_same_actions_bitwise_identical[arm]": 14,
    "test_view_selectors_gain.py::test_activegrasp_eq9_prefers_the_hidden_side_with_the_shipped_model": 12,
    "test_view_selectors_gain.py::test_activegrasp_default_is_the_run_form_and_reports_its_noise": 12,
    "test_doc_snippets.py::test_a_doc_example_runs_alone[docs/grasp_policies.md:105]": 12,
    "test_env.py::test_check_env_procedural_without_warnings": 11,
    "test_grasp_data.py::test_generation_is_identical_with_1_and_2_workers": 11,
    "test_gsmap_ranking.py::test_default_resolution_ranks_like_128px": 10,
    "test_world.py::test_same_seed_same_actions_bitwise_identical[free_hand]": 10,
    "test_runner.py::test_ebm_method_records_the_probability_of_the_executed_grasp": 10,
    "test_doc_snippets.py::test_a_doc_example_runs_alone[docs/gaussian_map.md:392]": 10,
    "test_runner.py::test_a_trial_that_raises_is_recorded_and_the_others_go_on": 10,
    "test_world.py::test_world_history_does_not_leak_into_the_next_scene": 9,
    "test_gsmap_sim.py::test_map_reproduces_held_out_sim_view": 8,
    "test_doc_snippets.py::test_a_doc_example_runs_alone[docs/gaussian_map.md:363]": 8,
    "test_rl_wrapper.py::test_scenes_cycle_seeded": 7,
    "test_doc_snippets.py::test_a_doc_example_runs_alone[README.md:49]": 7,
    "test_world.py::test_scene_json_roundtrip_reproduces_the_state_bitwise": 7,
    "test_env.py::test_async_vector_env_runs_an_episode": 7,
    "test_grasp_data.py::test_ycb_test_split": 6,
    "test_env.py::test_same_seed_same_actions_identical_everything": 6,
    "test_calibrate_ebm.py::test_one_real_isolated_ycb_trial_is_recorded_and_resumed": 6,
    "test_primitives.py::test_names": 6,
}
"""Rough seconds of the slowest tests on the 2-core machine (from ``--durations``; only their order matters).
``make test`` runs two pytest-xdist processes with ``--dist loadgroup --no-loadscope-reorder``: the work units
(a test, or the tests sharing a module-scoped fixture, see :func:`_fixture_groups`) are handed out longest
first, so no long unit is left to end the run on one process while the other idles."""


def _fixture_groups(items) -> dict:
    """Each item's group (None: runs alone): tests that share a module-scoped fixture stay on one process, so the
    fixture is built once (union of all the module fixtures each test uses)."""
    parent: dict[str, str] = {}

    def find(k: str) -> str:
        while parent.setdefault(k, k) != k:
            k = parent[k]
        return k

    keys = {}
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        defs = info.name2fixturedefs.items() if info is not None else ()
        ks = [f"{item.path.name}::{name}" for name, fds in defs if fds and fds[-1].scope == "module"]
        keys[item] = ks
        for k in ks[1:]:
            parent[find(k)] = find(ks[0])
    return {item: (find(ks[0]) if ks else None) for item, ks in keys.items()}


def pytest_collection_modifyitems(session, config, items):
    groups = _fixture_groups(items)
    unit = {item: groups[item] or item.nodeid for item in items}
    cost: dict[str, float] = {}
    for item in items:
        cost[unit[item]] = cost.get(unit[item], 0.0) + SECONDS.get(f"{item.path.name}::{item.name}", 0.0)
        if groups[item] is not None:
            item.add_marker(pytest.mark.xdist_group(groups[item]))
    first = {}
    for i, item in enumerate(items):
        first.setdefault(unit[item], i)
    items.sort(key=lambda item: (-cost[unit[item]], first[unit[item]]))  # stable: a unit's tests keep their order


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


def protocol_members(proto: type) -> set[str]:
    """Names a Protocol of ``activegrasp_env.world_api`` declares: attributes, properties, methods (inherited too)."""
    names: set[str] = set()
    for cls in proto.__mro__:
        if cls.__module__ != "activegrasp_env.world_api":
            continue
        names |= set(cls.__dict__.get("__annotations__", {}))
        names |= {n for n, v in cls.__dict__.items() if not n.startswith("_") and (callable(v) or isinstance(v, property))}
    return names
