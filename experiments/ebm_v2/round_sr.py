"""Each mining round's policy, scored as it would grasp: success on the training scenes, val objects apart.

    python -m experiments.ebm_v2.round_sr --rounds data/grasps/train data/grasps/train_r1 data/grasps/train_r2 \
        --out experiments/ebm_v2/results/round_sr.json

A mining round labels a policy's first ``per_scene`` ranked grasps of a scene with the full executor. The executor
tries a ranked list in order and executes the first row its planner accepts, so the first mined row whose outcome is
not Invalid (a collision at the pose or on the path, a deviation) is the grasp the policy would execute there, and
its outcome is the policy's outcome on that scene; Invalid when all its rows are. That makes each round a
validation SR in simulated clutter of training objects (issue 32, item 3) at no extra simulation: on the scenes
whose target is a held-out (val) object, for the model that was trained without them.

A round's rows are those a dataset holds beyond its predecessor's (``--rounds`` lists the chain, oldest first).
Rounds are compared paired on the scenes both mined (exact McNemar on the discordant scenes). The views are the
dataset's (1-4 random ones around the target), not the benchmark's protocol, and the hand is free (no arm
reachability), so this ranks models; it does not predict a benchmark row.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

INVALID = 3
"""The index of Outcome.INVALID in a shard's ``outcome`` codes (success, drop, fail, invalid)."""


def _scene_rows(root: Path) -> tuple[dict, dict]:
    """{scene index: on-policy outcome codes in order}, {scene index: target name}, over every shard of a dataset."""
    from activegrasp_env.grasp_data.scene_record import SOURCES
    from activegrasp_env.grasp_data.shards import read_shard

    code = SOURCES.index("on_policy")
    manifest = json.loads((root / "manifest.json").read_text())
    rows, targets = {}, {}
    for name in sorted(manifest["shards"]):
        a = read_shard(root / name)
        off = a["grasp_offsets"]
        for i, s in enumerate(a["scene_index"]):
            lo, hi = int(off[i]), int(off[i + 1])
            rows[int(s)] = a["outcome"][lo:hi][a["source"][lo:hi] == code].astype(int)
            targets[int(s)] = str(a["target_name"][i])
    return rows, targets


def executed_outcome(codes: np.ndarray) -> int:
    """The outcome code of the first row the planner accepts (Invalid if none)."""
    ok = codes[codes != INVALID]
    return int(ok[0]) if len(ok) else INVALID


def rounds(paths: list[Path]) -> tuple[list[dict], dict, set]:
    """Per round: {scene: executed outcome code}; the targets; the val objects."""
    manifest = json.loads((paths[-1] / "manifest.json").read_text())
    val = set(manifest["split"]["val_objects"])
    prev, _ = _scene_rows(paths[0])
    out, targets = [], {}
    for p in paths[1:]:
        cur, targets = _scene_rows(p)
        out.append({s: executed_outcome(r[len(prev.get(s, ())):]) for s, r in cur.items() if len(r) > len(prev.get(s, ()))})
        prev = cur
    return out, targets, val


def summary(res: dict, scenes: list[int]) -> dict:
    codes = np.array([res[s] for s in scenes])
    n = len(codes)
    names = ("success", "drop", "fail", "invalid")
    return {"scenes": n, **{k: round(float((codes == i).mean()), 4) if n else None for i, k in enumerate(names)}}


def write_report(path: str | None, report: dict) -> None:
    """The figures as indented JSON at ``path`` (its folder made), if a path is given."""
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(report, indent=1) + "\n")


def main(argv=None) -> int:
    from benchmarks.stats import mcnemar_exact, wilson

    ap = argparse.ArgumentParser(prog="python -m experiments.ebm_v2.round_sr", description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", nargs="+", required=True, help="the dataset chain, oldest first (generate, round 1, ...)")
    ap.add_argument("--out", default=None, help="write the figures here (JSON)")
    a = ap.parse_args(argv)
    paths = [Path(p) for p in a.rounds]
    if len(paths) < 2:
        raise SystemExit("--rounds needs a dataset and at least one mined round after it")
    res, targets, val = rounds(paths)
    report = {"rounds": [str(p) for p in paths[1:]], "per_round": [], "paired": []}
    for k, r in enumerate(res, 1):
        for split in ("val", "train"):
            sc = sorted(s for s in r if (targets[s] in val) == (split == "val"))
            row = {"round": k, "objects": split, **summary(r, sc)}
            succ = sum(r[s] == 0 for s in sc)
            row["success_95ci"] = [round(x, 4) for x in wilson(succ, len(sc))] if sc else None
            report["per_round"].append(row)
            print(f"round {k} ({paths[k]}), {split} objects: {row}")
    for k in range(1, len(res)):
        a_, b_ = res[k - 1], res[k]
        for split in ("val", "train"):
            common = sorted(s for s in set(a_) & set(b_) if (targets[s] in val) == (split == "val"))
            sa = np.array([a_[s] == 0 for s in common])
            sb = np.array([b_[s] == 0 for s in common])
            lost, gained = int((sa & ~sb).sum()), int((~sa & sb).sum())
            row = {"rounds": [k, k + 1], "objects": split, "scenes": len(common),
                   "success": [round(float(sa.mean()), 4), round(float(sb.mean()), 4)],
                   "drop": [round(float(np.mean([a_[s] == 1 for s in common])), 4),
                            round(float(np.mean([b_[s] == 1 for s in common])), 4)],
                   "only_earlier": lost, "only_later": gained, "p_mcnemar": round(mcnemar_exact(lost, gained), 4)}
            report["paired"].append(row)
            print(f"paired rounds {k} vs {k + 1}, {split} objects: {row}")
    write_report(a.out, report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
