"""The README's demo: build a scene, take the two initial views, grasp, and save the images.

Run: ``python -m benchmarks.demo [--out out/demo] [--seed 0] [--object-set procedural]``
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks.sheets import save_view_sheet


def main(argv: list[str] | None = None) -> None:
    """Run the demo and print what happened."""
    from activegrasp_env.config import WorldConfig
    from activegrasp_env.geometry import matrix_to_quat
    from activegrasp_env.protocol import ProtocolConfig, initial_view_poses
    from activegrasp_env.types import Grasp
    from activegrasp_env.world import World

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/demo")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--object-set", default="procedural", choices=["procedural", "ycb"])
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    with World(WorldConfig(object_set=a.object_set)) as world:
        scene = world.reset(seed=a.seed)
        print(f"scene (seed {a.seed}): {len(scene.objects)} objects, target {scene.target_name!r}")
        scene.save(out / "scene.json")
        views = []
        for i, pose in enumerate(initial_view_poses(ProtocolConfig())):
            rep = world.move_camera_to(pose)
            print(f"initial view {i}: moved={rep.ok} {rep.reason} path {rep.hand_path_length:.2f} m, {rep.sim_time:.2f} s sim")
            views.append(world.capture())
        # A top-down grasp over the observed target points, closing across their narrow side.
        pts = np.concatenate([v.points_world(v.target_mask) for v in views])
        if len(pts) < 10:
            print("the target is not visible in the initial views: no grasp")
            grasps = []
        else:
            _, vecs = np.linalg.eigh(np.cov((pts[:, :2] - pts[:, :2].mean(0)).T))
            y = np.array([*vecs[:, 0], 0.0])
            z = np.array([0.0, 0.0, -1.0])
            R = np.stack([np.cross(y, z), y, z], axis=1)
            grasps = [Grasp(np.array([*pts[:, :2].mean(0), max(pts[:, 2].max() - 0.02, 0.01)]), matrix_to_quat(R), 0.08)]
        res = world.execute_grasps(grasps)
        print(f"grasp: {res.outcome.value} (row {res.executed_index}) {res.reason} {res.rejections}")
        sheet = save_view_sheet(views, out / "views.png", titles=[f"initial view {i}" for i in range(len(views))])
        print(f"wrote {sheet} and {out / 'scene.json'}")


if __name__ == "__main__":
    main()
