"""A protocol's (scene, target) pairs as a scene pool: training envs drawn like a benchmark protocol.

    python -m benchmarks.protocol_pool --protocol occluded-train --out assets/scenes/pool/procedural/occluded.json

The pool index (:class:`activegrasp_env.scene.ScenePool`) lists, once each, the (scene file, target) pairs of the
protocol's first repetition, in trial order; an env given it (``scene_source="pool", scene_pool=<the index
file>``, with the protocol's env settings) resets into the protocol's scenes and targets, drawn by its own seed.
So the RL agent of issue 33 trains on the trials of ``occluded-train`` (the shipped procedural pool's scenes, the
targets the first initial view sees least) as the benchmark's ``occluded`` draws YCB trials, and
``activegrasp bench table --protocol occluded-train`` measures the same trials' headroom. The index also keeps the
protocol's name, hash and env settings (``env``), which the training env should match.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from .protocol import load_protocol, protocol_hash, trial_list


def pool_index(protocol, out: str | Path) -> dict:
    """The pool index of ``protocol``'s (scene, target) pairs, with its files relative to ``out``'s folder."""
    from activegrasp_env.scene import Scene

    proto = load_protocol(protocol)
    trials = trial_list(proto)
    first = [t for t in trials if t.repeat == 0]
    if not first:
        raise ValueError(f"protocol {proto.name!r} has no trials to make a pool of")
    here = Path(out).resolve().parent
    names: set[str] = set()
    entries = []
    for t in first:
        scene = Scene.load(t.scene_file)
        names |= {o.name for o in scene.objects}
        entries.append({"file": os.path.relpath(Path(t.scene_file).resolve(), here), "seed": t.scene_seed,
                        "target": t.target_name})
    return {"object_set": proto.object_set, "num_objects": proto.num_objects, "object_names": sorted(names),
            "protocol": proto.name, "protocol_hash": protocol_hash(proto, trials), "env": proto.env_kwargs(),
            "scenes": entries}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.protocol_pool", description=__doc__.splitlines()[0])
    ap.add_argument("--protocol", required=True, help="a shipped protocol name or a .toml path")
    ap.add_argument("--out", required=True, help="the pool index file to write (a .json path)")
    a = ap.parse_args(argv)
    if not a.out.endswith(".json"):
        ap.error(f"--out must be a .json file (a pool index), got {a.out!r}")
    index = pool_index(a.protocol, a.out)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(index, indent=1) + "\n")
    print(f"{a.out}: {len(index['scenes'])} (scene, target) pairs of {index['protocol']} "
          f"({len({e['file'] for e in index['scenes']})} scenes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
