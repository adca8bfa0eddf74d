"""Generate fixed benchmark scene files (JSON) from consecutive seeds.

Run: ``python -m benchmarks.make_scenes --object-set ycb --count 20 --out assets/scenes/ycb``
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from tqdm import tqdm


def main(argv: list[str] | None = None) -> None:
    """Write ``count`` scenes (seeds ``first_seed`` ...) and an index file."""
    from activegrasp_env.config import WorldConfig
    from activegrasp_env.world import World

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object-set", default="procedural", choices=["procedural", "ycb"])
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    index = []
    with World(WorldConfig(object_set=a.object_set)) as world:
        for seed in tqdm(range(a.first_seed, a.first_seed + a.count), desc=f"{a.object_set} scenes"):
            scene = world.generate_scene(seed)
            name = f"{seed:04d}.json"
            scene.save(out / name)
            index.append({"file": name, "seed": seed, "target": scene.target_name})
    (out / "index.json").write_text(json.dumps({"object_set": a.object_set, "scenes": index}, indent=1) + "\n")
    print(f"wrote {len(index)} scenes to {out}")


if __name__ == "__main__":
    main()
