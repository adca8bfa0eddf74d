"""How often the friction-cone check flags ``ebm-centred``'s ranked grasps on the benchmark's own views.

    python -m experiments.cone_check --trials 22 --out experiments/cone_check/results/flags.jsonl
    python -m experiments.cone_check --report experiments/cone_check/results/flags.jsonl

For each of the first ``--trials`` trials of paper100, the episode of ``random+ebm-centred`` is played up to the grasp
decision (same protocol, scene, target and seed as the runner's, so the same views), ``ebm-centred``'s 16 ranked grasps
are asked for with the runner's seed, and the observed contact angle of each (:mod:`policies.grasping.contact`) is
recorded: over the cone, within it, or no observed surface between the pads (NaN). Resumable, one line per trial.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


class _Decision(Exception):
    pass


class _Capture:
    def __init__(self):
        self.views, self.seed = None, None

    def predict(self, views, max_grasps: int = 16, seed: int | None = None):
        self.views, self.seed = list(views), seed
        raise _Decision


def run(a) -> int:
    import gymnasium as gym
    import torch

    torch.set_num_threads(1)
    import activegrasp_env  # noqa: F401  (registers the envs)
    from activegrasp_env.ids import env_id_for
    from benchmarks.methods import build, parse_method
    from benchmarks.protocol import load_protocol, trial_list
    from policies.episode import Episode, play_episode
    from policies.grasping.contact import ContactCheckConfig, contact_angles, observed_surface
    from policies.grasping.ebm import se3
    from policies.grasping.registry import make_grasp_policy

    proto = load_protocol("paper100")
    method = parse_method("random+ebm-centred")
    kwargs = proto.env_kwargs(view_budget=method.view_budget(proto.view_budget))
    env = gym.make(env_id_for(kwargs.pop("object_set")), max_episode_steps=max(129, kwargs["view_budget"] + 1),
                   disable_env_checker=True, **kwargs)
    selector, _ = build(method)
    policy, cfg = make_grasp_policy("ebm-centred"), ContactCheckConfig()
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    seen = {json.loads(l)["trial"] for l in out.read_text().splitlines() if l.strip()} if out.exists() else set()
    with out.open("a") as f:
        for t in trial_list(proto)[: a.trials]:
            if t.index in seen:
                continue
            cap = _Capture()
            try:
                play_episode(env, selector, cap, seed=t.seed, options={"scene": t.scene_file, "target": t.target},
                             episode=Episode())
            except _Decision:
                pass
            rows, p = policy.predict(cap.views, 16, seed=cap.seed)
            ok = np.isfinite(rows).all(axis=1)
            T, w = se3.rows_to_poses(torch.as_tensor(rows[ok], dtype=torch.float32)[None])
            pts, normals = observed_surface(cap.views, cfg)
            ang = contact_angles(T[0].double().numpy(), w[0].double().numpy(), pts, normals, cfg)
            rec = {"trial": t.index, "surface_points": int(len(pts)), "p_success": np.round(p[ok], 4).tolist(),
                   "angle": [None if not np.isfinite(x) else round(float(x), 1) for x in ang]}
            f.write(json.dumps(rec) + "\n")
            f.flush()
            print(f"trial {t.index}: {sum(x is not None and x > cfg.max_angle for x in rec['angle'])} of {len(ang)} over "
                  f"the cone, {sum(x is None for x in rec['angle'])} with no surface", file=sys.stderr, flush=True)
    env.close()
    return 0


def report(paths) -> str:
    from policies.grasping.contact import ContactCheckConfig

    cone = ContactCheckConfig().max_angle
    rows = [json.loads(l) for p in paths for l in Path(p).read_text().splitlines() if l.strip()]
    ang = [np.array([np.nan if x is None else x for x in r["angle"]]) for r in rows]
    over = np.concatenate([a > cone for a in ang])
    nan = np.concatenate([~np.isfinite(a) for a in ang])
    first_over = np.array([bool(a[0] > cone) for a in ang if len(a)])
    all_over = sum(bool(len(a) and (a > cone).all()) for a in ang)
    med = np.nanmedian(np.concatenate(ang))
    return "\n".join([
        f"{len(rows)} trials, {len(over)} ranked grasps (ebm-centred's 16 best): {over.mean():.2f} over the cone "
        f"({cone:.1f} deg), {nan.mean():.2f} with no observed surface between the pads; median observed angle {med:.1f} deg",
        f"the top-ranked grasp is over the cone in {first_over.sum()} of {len(first_over)} trials; every one of the 16 in "
        f"{all_over}",
    ])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.cone_check", description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=22)
    ap.add_argument("--out", default="experiments/cone_check/results/flags.jsonl")
    ap.add_argument("--report", nargs="+", default=None, help="summarise these JSONL files instead of running")
    a = ap.parse_args(argv)
    if a.report:
        print(report(a.report))
        return 0
    return run(a)


if __name__ == "__main__":
    raise SystemExit(main())
