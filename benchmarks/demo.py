"""The README's demo: a few full episodes of ActiveGrasp-Procedural-v0 with random next-best views and
the geometric (antipodal) grasp policy; prints each outcome and saves the views taken as one PNG sheet.

Run: ``python -m benchmarks.demo [--episodes 3] [--seed 0] [--out out/demo] [--env ActiveGrasp-Procedural-v0]``

The sheet has one block per episode: each view the env took (the 2 fixed initial views, then the chosen
ones) as colour above depth, the target object outlined in magenta, depth colour-mapped over 0.2-1.0 m.
The README's picture (``docs/demo_views.png``) is ``--episodes 2 --sheet-scale 0.5 --sheet docs/demo_views.png``.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym

import activegrasp_env  # noqa: F401  (registers the envs)
from activegrasp_env.observation import views_from_observation
from benchmarks.view_sheet import SheetStyle, save_episode_sheet
from policies.episode import play_episode
from policies.grasping.antipodal import AntipodalGraspPolicy
from policies.views import RandomViewSelector


def main(argv: list[str] | None = None) -> None:
    """Run the demo episodes and print what happened."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/demo")
    ap.add_argument("--env", default="ActiveGrasp-Procedural-v0")
    ap.add_argument("--sheet", default=None, help="path of the PNG sheet (default: <out>/views.png)")
    ap.add_argument("--sheet-scale", type=float, default=1.0, help="scale of each view in the sheet (0.5: 128 px tiles)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    env = gym.make(a.env)
    grasp_policy = AntipodalGraspPolicy()
    selector = RandomViewSelector(seed=a.seed)
    all_views, titles, labels, outcomes = [], [], [], []
    try:
        for ep in range(a.episodes):
            t0 = time.perf_counter()
            cols: list[str] = []

            def started(obs: dict, info: dict) -> None:
                print(f"episode {ep}: target {info['target_name']!r}, {info['num_reachable_candidates']} reachable "
                      "candidate views")
                cols.extend(f"initial {i + 1}" for i in range(int(obs["views_taken"])))

            def viewed(idx: int, step_info: dict) -> None:
                print(f"  view {idx}: {'taken' if step_info.get('view_taken') else step_info.get('view_rejected')}")
                if step_info.get("view_taken"):
                    cols.append(f"candidate {idx}")

            played = play_episode(env, selector, grasp_policy, seed=a.seed + ep, reset_selector=False,
                                  on_reset=started, on_view=viewed)
            info, target = played.end, played.reset_info["target_name"]
            views = views_from_observation(played.observation)
            outcomes.append(info["outcome"])
            why = f" ({info['outcome_reason']})" if info["outcome_reason"] else ""
            print(f"  grasp: {info['outcome']}{why}, row {info['executed_index']}, reward {played.reward:.0f}, "
                  f"camera path {info['camera_path_length']:.2f} m, {time.perf_counter() - t0:.1f} s wall")
            all_views.append(views)
            labels.append(cols)
            titles.append(f"episode {ep}: target '{target}' (outlined), {len(views)} views -> grasp {info['outcome']}")
    finally:
        env.close()
    sheet_path = Path(a.sheet) if a.sheet else out / "views.png"
    sheet = save_episode_sheet(all_views, sheet_path, titles=titles, column_labels=labels, style=SheetStyle(scale=a.sheet_scale))
    n_succ = outcomes.count("success")
    print(f"success rate {n_succ}/{len(outcomes)}; outcomes {outcomes}; views saved to {sheet}")


if __name__ == "__main__":
    main()
