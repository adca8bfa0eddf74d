"""The small network against v2 as each would grasp in simulated clutter of training objects, paired scene by scene.

    activegrasp data mine --data data/grasps/train_r1 --out data/grasps/train_r1_small \
        --policy experiments.ebm_small.policy:SmallCentred --per-scene 8 --workers 2 --scenes 400
    python -m experiments.ebm_small.compare --base data/grasps/train_r1 \
        --rounds v2=data/grasps/train_r2 small=data/grasps/train_r1_small --out experiments/ebm_small/results/val_sr.json

Each ``NAME=DATASET`` is a mining round on ``--base``'s scenes (``train_r2``: ``ebm-v2-centred``'s 8 first-ranked
grasps on the first 400 scenes of ``train_r1``, mined in round 2). The executed grasp of a round on a scene is its
first row the planner accepts (``experiments.ebm_v2.round_sr``), so each round is the policy's SR on those scenes
with the free hand and the dataset's views; scenes whose target is a held-out (val) object are the validation set,
never trained on by either model.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    from benchmarks.stats import mcnemar_exact, wilson
    from experiments.ebm_v2.round_sr import rounds, summary, write_report

    ap = argparse.ArgumentParser(prog="python -m experiments.ebm_small.compare", description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the dataset both rounds mined")
    ap.add_argument("--rounds", nargs=2, required=True, metavar="NAME=DATASET")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    named = [r.split("=", 1) for r in a.rounds]
    res = {}
    for name, path in named:
        (r,), targets, val = rounds([Path(a.base), Path(path)])
        res[name] = r
    (na, ra), (nb, rb) = [(n, res[n]) for n, _ in named]
    report = {"base": a.base, "rounds": dict(named), "splits": []}
    for split in ("val", "train"):
        common = sorted(s for s in set(ra) & set(rb) if (targets[s] in val) == (split == "val"))
        sa = np.array([ra[s] == 0 for s in common])
        sb = np.array([rb[s] == 0 for s in common])
        row = {"objects": split, na: summary(ra, common), nb: summary(rb, common),
               f"only_{na}": int((sa & ~sb).sum()), f"only_{nb}": int((~sa & sb).sum())}
        row["p_mcnemar"] = round(mcnemar_exact(row[f"only_{na}"], row[f"only_{nb}"]), 4)
        for n, s in ((na, sa), (nb, sb)):
            row[n]["success_95ci"] = [round(x, 4) for x in wilson(int(s.sum()), len(s))] if len(s) else None
        report["splits"].append(row)
        print(json.dumps(row))
    write_report(a.out, report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
