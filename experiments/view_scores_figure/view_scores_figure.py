"""A small figure of one selector's scores of all 128 candidate views on one scene (for docs/view_selectors.md).

Run: ``python -m experiments.view_scores_figure --selector fisherrf [--env ActiveGrasp-YCB-v0] [--seed 0] [--out PATH]``

The env is reset (seed ``--seed``: the two fixed initial views are taken), the selector (by name or import path,
default settings) scores every candidate (the observation's ``candidate_mask`` set to 1 everywhere, so the
unreachable ones get a score too), and the figure shows the first view (target outlined in green) next to
the candidate camera positions around the target, coloured by score: filled circles are reachable candidates,
crosses unreachable ones, the red ring is the selector's choice among the reachable ones, black triangles the
initial views, the green star the target estimate (the origin of the axes). Written to
``docs/view_scores_<selector>.png`` by default (palette PNG, well under 150 KB).
"""
from __future__ import annotations

import argparse
import io
import os
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]  # the repository (this file is experiments/view_scores_figure/...)


def scene_scores(selector_name: str, env_id: str, seed: int) -> dict:
    """Reset the env, score all candidates with the selector; returns what the figure needs."""
    import gymnasium as gym

    import activegrasp_env  # noqa: F401
    from activegrasp_env.observation import views_from_observation
    from policies.views import make_selector

    sel = make_selector(selector_name)
    env = gym.make(env_id)
    try:
        obs, info = env.reset(seed=seed)
    finally:
        env.close()
    sel.reset(seed=seed)
    offered = dict(obs, candidate_mask=np.ones_like(obs["candidate_mask"]))
    sel.select(offered)
    scores = np.asarray(sel.last_scores, dtype=np.float64)
    reachable = obs["candidate_mask"].astype(bool)
    best = int(np.flatnonzero(reachable)[np.nanargmax(scores[reachable])])
    return {
        "scores": scores, "reachable": reachable, "best": best, "view": views_from_observation(obs)[0],
        "candidates": np.asarray(obs["candidate_poses"])[:, :3, 3], "initial": np.asarray(obs["camera_poses"])[
            np.asarray(obs["view_valid"]).astype(bool)][:, :3, 3], "centre": np.asarray(info["centroid_estimate"]),
        "target": info["target_name"], "timings": dict(sel.last_timings),
    }


def draw(d: dict, selector_name: str, path: Path) -> int:
    """Write the figure as a palette PNG; returns its size in bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    fig = plt.figure(figsize=(8.0, 3.6), dpi=90)
    ax0 = fig.add_subplot(1, 2, 1)
    v = d["view"]
    ax0.imshow(v.rgb)
    ax0.contour(v.target_mask.astype(float), levels=[0.5], colors="lime", linewidths=1.6)
    ax0.set_title(f"initial view 1 (target '{d['target']}' outlined in green)", fontsize=9)
    ax0.axis("off")
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    c, s, r = d["candidates"] - d["centre"], d["scores"], d["reachable"]
    vmin, vmax = np.nanmin(s), np.nanmax(s)
    kw = dict(cmap="viridis", vmin=vmin, vmax=vmax)
    sc = ax.scatter(c[r, 0], c[r, 1], c[r, 2], c=s[r], s=22, marker="o", depthshade=False, **kw)
    ax.scatter(c[~r, 0], c[~r, 1], c[~r, 2], c=s[~r], s=18, marker="x", depthshade=False, **kw)
    b = c[d["best"]]
    ax.scatter([b[0]], [b[1]], [b[2]], s=110, facecolors="none", edgecolors="red", linewidths=1.5, depthshade=False)
    ini = d["initial"] - d["centre"]
    ax.scatter(ini[:, 0], ini[:, 1], ini[:, 2], s=30, marker="^", c="black", depthshade=False)
    ax.scatter([0], [0], [0], s=60, marker="*", c="lime", edgecolors="black", linewidths=0.5, depthshade=False)
    ax.set_xlabel("x (m)", fontsize=7, labelpad=-6)
    ax.set_ylabel("y (m)", fontsize=7, labelpad=-6)
    ax.set_zlabel("z (m)", fontsize=7, labelpad=-6)
    ax.tick_params(labelsize=6, pad=-2)
    ax.view_init(elev=35, azim=200)
    ax.set_title(f"{selector_name}: scores of {len(s)} candidates (o reachable, x not; red: chosen)", fontsize=9)
    cb = fig.colorbar(sc, ax=ax, shrink=0.7, pad=0.08)
    cb.ax.tick_params(labelsize=6)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    buf.seek(0)
    img = Image.open(buf).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path, optimize=True)
    return path.stat().st_size


def main(argv: list[str] | None = None) -> None:
    """Make the figure for one selector."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--selector", required=True, help="registered name or import path 'pkg.mod:Class'")
    ap.add_argument("--env", default=None, help="default: ActiveGrasp-YCB-v0 if $ACTIVEGRASP_YCB_DIR is set, else Procedural")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="default: docs/view_scores_<selector>.png")
    a = ap.parse_args(argv)
    env_id = a.env or ("ActiveGrasp-YCB-v0" if os.environ.get("ACTIVEGRASP_YCB_DIR") else "ActiveGrasp-Procedural-v0")
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in a.selector)
    out = Path(a.out) if a.out else ROOT / "docs" / f"view_scores_{safe}.png"
    d = scene_scores(a.selector, env_id, a.seed)
    size = draw(d, a.selector, out)
    s = d["scores"]
    print(f"{a.selector} on {env_id} seed {a.seed} (target {d['target']!r}): scores {np.nanmin(s):.4g}..{np.nanmax(s):.4g}, "
          f"chosen candidate {d['best']}, timings {({k: round(v, 3) for k, v in d['timings'].items()})}; "
          f"wrote {out} ({size / 1024:.0f} KB)")


if __name__ == "__main__":
    main()
