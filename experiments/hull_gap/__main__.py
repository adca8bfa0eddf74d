"""How far each YCB object's collision shape (the V-HACD compound the simulator grasps) lies from its visual mesh (the
surface the cameras see and the grasp model reads), beside the object's drop rate in the benchmark.

    python -m experiments.hull_gap --out experiments/hull_gap/results.json

For each object: 20,000 points sampled on the visual mesh (seeded); the distance of each to the collision compound's
surface (the nearest of its convex pieces; negative inside). Reported: the share of the visible surface the hulls
leave more than 2 mm outside or inside it, and the 95th percentile of the absolute gap. The drop rates are the drop
study's (``experiments/drop_anatomy``: random+ebm-centred on paper400's first 175 trials), by target.
"""
from __future__ import annotations

import argparse
import json
import os
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def drop_rates() -> dict[str, tuple[int, int]]:
    trials, drops = Counter(), Counter()
    for f in sorted((ROOT / "experiments/drop_anatomy/results").glob("drops.*.jsonl")):
        for line in f.read_text().splitlines():
            r = json.loads(line)
            trials[r["target"]] += 1
            drops[r["target"]] += r["outcome"] == "drop"
    return {k: (trials[k], drops[k]) for k in trials}


def _pieces(collision_obj: Path) -> list[np.ndarray]:
    """The vertices of each ``o`` group of an OBJ (one convex piece each, as pybullet loads it)."""
    groups, cur = [], None
    for line in collision_obj.read_text().splitlines():
        if line.startswith("o "):
            cur = []
            groups.append(cur)
        elif line.startswith("v ") and cur is not None:
            cur.append([float(x) for x in line.split()[1:4]])
    return [np.array(g) for g in groups if len(g) >= 4]


def gap(visual_obj: Path, collision_obj: Path, n: int = 20_000, seed: int = 0) -> dict:
    """Distances from the visual surface to the compound of hulls: 0 inside a hull, else the distance to the
    nearest hull's face planes (a lower bound of the Euclidean distance, exact where a face is nearest)."""
    import trimesh

    vis = trimesh.load(visual_obj, force="mesh", process=False)
    pts, _ = trimesh.sample.sample_surface(vis, n, seed=seed)
    pieces = _pieces(collision_obj)
    d = np.full(len(pts), np.inf)
    volume = 0.0
    for v in pieces:
        h = trimesh.convex.convex_hull(v)
        volume += float(h.volume)
        s = ((pts[:, None, :] - h.triangles[None, :, 0, :]) * h.face_normals[None]).sum(-1).max(1)
        d = np.minimum(d, np.maximum(s, 0.0))
    hull_of_visual = float(trimesh.convex.convex_hull(vis.vertices).volume)
    return {"hulls": len(pieces), "visual_outside_hulls_2mm": round(float((d > 0.002).mean()), 4),
            "visual_gap_p95_mm": round(float(np.percentile(d, 95) * 1000), 2),
            "visual_gap_max_mm": round(float(d.max() * 1000), 2),
            "hull_volume_over_convex_hull": round(volume / hull_of_visual, 3)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ycb", default=os.environ.get("ACTIVEGRASP_YCB_DIR"))
    ap.add_argument("--out", default=str(ROOT / "experiments/hull_gap/results.json"))
    a = ap.parse_args(argv)
    from activegrasp_env.objects import get_object_set

    objs = get_object_set("ycb", root=a.ycb)
    rates = drop_rates()
    rows = {}
    for name in objs.names():
        urdf = Path(objs.spec(name).urdf_path)
        rows[name] = {**gap(Path(a.ycb) / name / "textured.obj", urdf.parent / "collision.obj"),
                      "trials": rates.get(name, (0, 0))[0], "drops": rates.get(name, (0, 0))[1]}
        print(name, rows[name], flush=True)
    Path(a.out).write_text(json.dumps(rows, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
