"""How much of each scene object the first fixed initial view sees: the visible fraction behind a protocol's
``[targets] rule = "least-visible"`` (the ``occluded`` protocol).

    python -m benchmarks.target_visibility --scenes assets/scenes/ycb      # -> assets/scenes/ycb/visibility.json
    python -m benchmarks.target_visibility --scenes assets/scenes/ycb --eye 0.25 -0.4 0.15 --out side.json

For every object of a scene: the arm moves the wrist camera to the first fixed initial view (as the env's reset
does), the object's pixels are counted in that view of the whole scene (``visible``), then in the same camera
pose with the object alone on the table (``alone``: nothing in front of it); the visible fraction is
``visible / alone`` (0 for an object the view cannot see at all, None for one outside the image even alone). It
is the fraction of the object's *image footprint* the clutter leaves visible, not of its surface (one view sees
at most about half of any surface). The figures depend on the renderer's bits, so they are measured once and
committed beside the scenes with the view and renderer they were measured with; a protocol reads them and never
re-renders, so its trial list is the same on every host.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

VISIBILITY_FILE = "visibility.json"
"""The file name, in a scene folder, of the measured fractions."""


def scene_visibility(world, scene, view_pose: np.ndarray) -> dict:
    """``{"visible": [...], "alone": [...], "fraction": [...]}`` (pixels, per object in scene order) of one scene."""
    from activegrasp_env.scene import Scene

    world.load_scene(scene)
    rep = world.move_camera_to(view_pose, nearest_roll=True)
    if not rep.ok:
        raise RuntimeError(f"the initial view is not reachable in this scene: {rep.reason}")
    pose = world.camera_pose()
    visible = [int(world.camera.render(pose, world.body_ids[i]).target_mask.sum()) for i in range(len(scene.objects))]
    alone = []
    for o in scene.objects:
        world.load_scene(Scene(scene.object_set, (o,), 0))
        alone.append(int(world.camera.render(pose, world.body_ids[0]).target_mask.sum()))
    frac = [min(1.0, v / a) if a > 0 else math.nan for v, a in zip(visible, alone)]
    return {"visible": visible, "alone": alone, "fraction": [round(f, 4) if math.isfinite(f) else None for f in frac]}


def measure(scene_dir: str | Path, count: int | None = None, progress: bool = True,
            eye: tuple[float, float, float] | None = None) -> dict:
    """The visibility of every object of the first ``count`` scenes of ``scene_dir/index.json``, from the first
    fixed initial view (``eye``: from that camera position instead, as a protocol's ``[env] initial_eyes``)."""
    from tqdm import tqdm

    from activegrasp_env.env_config import EnvConfig
    from activegrasp_env.protocol import initial_view_poses
    from activegrasp_env.scene import Scene
    from activegrasp_env.world import World

    scene_dir = Path(scene_dir)
    index = json.loads((scene_dir / "index.json").read_text())["scenes"][:count]
    first = Scene.load(scene_dir / index[0]["file"])
    cfg = EnvConfig(object_set=first.object_set, num_initial_views=1, initial_eyes=None if eye is None else [eye])
    proto = cfg.protocol()
    pose = initial_view_poses(proto)[0]
    world = World(cfg.world_config())
    out = {"view": {"eye": list(proto.initial_eyes[0]), "look_at": list(proto.initial_look_at),
                    "image_size": list(cfg.width_height), "renderer": world.camera.config.renderer},
           "scenes": {}}
    try:
        for e in tqdm(index, desc="visibility", unit="scene", disable=not progress):
            scene = Scene.load(scene_dir / e["file"])
            out["scenes"][Path(e["file"]).stem] = {"objects": [o.name for o in scene.objects],
                                                    **scene_visibility(world, scene, pose)}
    finally:
        world.close()
    return out


def load_visibility(scene_dir: str | Path, name: str = VISIBILITY_FILE,
                    eye: tuple[float, float, float] | None = None) -> dict[str, list[float]]:
    """scene file stem -> per-object visible fractions (NaN: outside the image), from ``scene_dir/name``.
    ``eye``: the camera position the figures must have been measured from (ValueError naming both if not)."""
    path = Path(scene_dir) / name
    if not path.exists():
        how = "" if eye is None else " --eye " + " ".join(f"{v:g}" for v in eye) + f" --out {path}"
        raise FileNotFoundError(f"{path} is missing: measure it with `python -m benchmarks.target_visibility "
                                f"--scenes {scene_dir}{how}`")
    data = json.loads(path.read_text())
    measured = data.get("view", {}).get("eye")
    if eye is not None and (measured is None or not np.allclose(measured, eye, atol=1e-6)):
        raise ValueError(f"{path} was measured from the eye {measured}, but the first initial view is at {list(eye)}: "
                         f"measure it from that eye (python -m benchmarks.target_visibility --scenes {scene_dir} "
                         f"--eye {' '.join(f'{v:g}' for v in eye)} --out FILE) and name FILE in [targets] visibility")
    return {k: [math.nan if f is None else float(f) for f in v["fraction"]] for k, v in data["scenes"].items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.target_visibility", description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="assets/scenes/ycb", help="a scene folder with index.json")
    ap.add_argument("--count", type=int, default=None, help="the first N scenes (default: all)")
    ap.add_argument("--out", default=None, help=f"output file (default: <scenes>/{VISIBILITY_FILE})")
    ap.add_argument("--eye", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                    help="measure from this camera position (a protocol's [env] initial_eyes) instead of the first "
                         "fixed initial view; write it elsewhere with --out")
    a = ap.parse_args(argv)
    if a.eye is not None and a.out is None:
        ap.error("--eye measures another view: give --out, so the committed figures of the first view stay")
    data = measure(a.scenes, a.count, eye=None if a.eye is None else tuple(a.eye))
    out = Path(a.out) if a.out else Path(a.scenes) / VISIBILITY_FILE
    out.write_text(json.dumps(data, indent=1) + "\n")
    fr = [f for s in data["scenes"].values() for f in s["fraction"] if f is not None]
    fr = np.array(fr)
    print(f"{out}: {len(data['scenes'])} scenes, {len(fr)} objects; visible fraction median {np.median(fr):.3f}, "
          f"10th percentile {np.percentile(fr, 10):.3f}; under 0.5: {np.sum(fr < 0.5)}, under 0.8: {np.sum(fr < 0.8)}, "
          f"not seen at all: {np.sum(fr == 0)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
