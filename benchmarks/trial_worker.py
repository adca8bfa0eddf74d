"""The trial worker: runs (method, trial) units of one protocol and returns their records.

A worker builds its envs (one per distinct env setting) and each method's policies on first use and reuses them;
each trial is one :func:`policies.episode.play_episode`, the loop the demo and the speed scripts share.
:meth:`TrialWorker.run` never raises: an exception becomes an ``"error"`` record naming the stage and holding
the traceback, and the env and policies of that method are rebuilt before its next trial. The backends
(:mod:`benchmarks.backends`) run workers in this process, in spawned processes or in Ray actors.
"""
from __future__ import annotations

import contextlib
import time
import traceback
from typing import Any, Callable

from policies.episode import Episode, play_episode

from .host import host_facts
from .methods import Method
from .protocol import Protocol, Trial
from .records import RunContext, error_record, jsonable, new_record, package_version
from .view_table import parse_table_selector, run_table_trial


class TrialWorker:
    """Runs trials of one protocol; envs (one per distinct setting) and each method's policies are built on
    first use and reused. :meth:`run` never raises (an Exception becomes an ``"error"`` record)."""

    def __init__(self, protocol: Protocol, protocol_digest: str, num_trials: int, threads: int | None = 1,
                 scenes: dict[str, dict] | None = None, keep_views=False):
        self.protocol = protocol
        self.keep_views = keep_views
        """True or a :class:`~benchmarks.trial_drawing.ThumbnailStyle`: draw each trial's thumbnails (in that
        style) and send them with its record, under :data:`benchmarks.kept_views.KEPT_KEY` (``bench run
        --keep-views``, the site's re-renders; the runner takes them out before writing the record)."""
        self.scenes = dict(scenes or {})
        """scene file -> its contents, read by the runner (so a remote worker needs no copy of the scene files)."""
        self._envs: dict[tuple, Any] = {}
        self._methods: dict[str, tuple[Any, Any]] = {}
        self._old_threads = None
        if threads:
            import torch

            self._old_threads = torch.get_num_threads()
            torch.set_num_threads(int(threads))
        self.context = RunContext(protocol=protocol.name, protocol_hash=protocol_digest, protocol_trials=num_trials,
                                  version=package_version(), renderer=protocol.renderer, host_facts=host_facts())
        """What every record shares; ``host_facts`` are those of the host that runs the trials
        (:mod:`benchmarks.host`)."""

    def _env(self, method: Method):
        import gymnasium as gym

        import activegrasp_env  # noqa: F401  (registers the envs)
        from activegrasp_env.ids import env_id_for

        kwargs = self.protocol.env_kwargs(view_budget=method.view_budget(self.protocol.view_budget))
        key = tuple(sorted((k, repr(v)) for k, v in kwargs.items()))
        if key not in self._envs:
            env_id = env_id_for(kwargs.pop("object_set"))
            self._envs[key] = gym.make(env_id, max_episode_steps=max(129, kwargs["view_budget"] + 1),
                                       disable_env_checker=True, **kwargs)
        return key, self._envs[key]

    def _policies(self, method: Method):
        from .methods import build

        if method.name not in self._methods:
            self._methods[method.name] = build(method)
        return self._methods[method.name]

    def close(self) -> None:
        for env in self._envs.values():
            with contextlib.suppress(Exception):
                env.close()
        self._envs.clear()
        if self._old_threads is not None:  # matters when trials ran in the caller's process (workers=0)
            import torch

            torch.set_num_threads(self._old_threads)

    def run(self, method: Method | dict, trial: Trial | dict, episode: Episode | None = None,
            on_reset: Callable[[Any, dict, dict], None] | None = None,
            on_view: Callable[[int, dict], None] | None = None) -> dict:
        """One trial of one method -> its JSON-safe record. For a caller that watches a re-run trial
        (``benchmarks.site``, ``activegrasp replay``), none of which changes the record: ``episode``, an
        :class:`~policies.episode.Episode` to fill (final observation, grasps, the selector's scores);
        ``on_reset(env, observation, info)`` after the reset and its checks; ``on_view(index, step_info)`` after
        each view (:func:`~policies.episode.play_episode`)."""
        method = method if isinstance(method, Method) else Method(**method)
        trial = trial if isinstance(trial, Trial) else Trial(**trial)
        t_start = time.perf_counter()
        rec = new_record(self.context, method, trial, method.view_budget(self.protocol.view_budget))
        ep = episode if episode is not None else Episode()
        setup_s, stage, env_key = 0.0, "setup", None

        def check_reset(_obs: dict, info: dict) -> None:
            if info["target_name"] != trial.target_name:
                raise RuntimeError(f"scene {trial.scene_file} has {info['target_name']!r} at index {trial.target}, the "
                                   f"protocol expected {trial.target_name!r} (scene file changed?)")
            rec["num_reachable_candidates"] = int(info["num_reachable_candidates"])
            rec["renderer"] = env.unwrapped.world_config.camera.renderer
            if on_reset is not None:
                on_reset(env, _obs, info)

        try:
            t = time.perf_counter()
            env_key, env = self._env(method)
            selector, policy = self._policies(method)
            rec["grasp_model_sha256"] = getattr(policy, "checkpoint_sha256", None)
            rec["selector_model_sha256"] = getattr(selector, "model_sha256", None)
            setup_s = time.perf_counter() - t
            stage = "episode"
            scene = self.scenes.get(trial.scene_file, trial.scene_file)
            table = parse_table_selector(method.selector)
            if table is not None:  # a view-outcome table trial: its rows, no episode of its own
                stage = "table"
                t = time.perf_counter()
                rec["table"] = run_table_trial(env, policy, table, trial, scene, on_reset=check_reset)
                rec.update(outcome="table", reason="a view-outcome table trial (its rows are in 'table')")
                ep.timings = {"table": time.perf_counter() - t}
            else:
                play_episode(env, selector, policy, seed=trial.seed, options={"scene": scene, "target": trial.target},
                             episode=ep, on_reset=check_reset, on_view=on_view)
                end = ep.end
                rec.update(outcome=end["outcome"], reason=end["outcome_reason"],
                           executed_index=int(end["executed_index"]), p_success=ep.executed_p_success,
                           views_taken=int(end["views_taken"]), camera_path_length=float(end["camera_path_length"]),
                           sim_time=float(end["sim_time"]), lift_height=float(end["lift_height"]))
        except Exception as e:  # recorded; the run goes on
            error_record(rec, f"{type(e).__name__}: {e}", ep.stage if stage == "episode" else stage,
                         traceback.format_exc())
            self._forget(env_key, method)
        rec["views"], rec["view_rejections"] = list(ep.chosen_views), [list(x) for x in ep.view_rejections]
        timings = {"setup": setup_s, **ep.timings}
        rec["timings"] = {k: (round(v, 4) if isinstance(v, float) else [round(x, 4) for x in v] if isinstance(v, list)
                              else v) for k, v in timings.items()}
        rec["wall_s"] = round(time.perf_counter() - t_start, 4)
        out = jsonable(rec)
        if self.keep_views and "table" not in rec:
            from .kept_views import KEPT_KEY, kept_payload

            out[KEPT_KEY] = kept_payload(out, ep, None if self.keep_views is True else self.keep_views)
        return out

    def _forget(self, env_key, method: Method) -> None:
        """After an error: rebuild the env and the method's policies before their next trial."""
        env = self._envs.pop(env_key, None) if env_key is not None else None
        if env is not None:
            with contextlib.suppress(Exception):
                env.close()
        self._methods.pop(method.name, None)


def _exit_with_parent(poll_s: float = 1.0) -> None:
    """End this process within ``poll_s`` of its parent's death (a runner killed by SIGTERM or SIGKILL alone, not
    its process group), rather than at the end of the trial in flight, whose record has nowhere to go."""
    import os
    import threading

    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent:
                os._exit(0)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def worker_main(conn, protocol: Protocol, digest: str, num_trials: int, threads: int | None,
                scenes: dict[str, dict], keep_views=False) -> None:
    """A worker process: trials in, records out, until told to stop or the parent goes away."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _exit_with_parent()
    worker = TrialWorker(protocol, digest, num_trials, threads, scenes, keep_views)
    try:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                return
            if msg is None:
                return
            method, trial = msg
            try:
                conn.send(worker.run(method, trial))
            except (BrokenPipeError, OSError):
                return
    finally:
        worker.close()
