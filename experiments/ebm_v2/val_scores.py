"""Grasp model v2 against v1 on the validation objects of the mined dataset: AP, ECE and per-scene ranking of p_S.

    python -m experiments.ebm_v2.val_scores --data data/grasps/train_r1 \
        --models v1=assets/models/ebm.pt v2=assets/models/ebm_v2.pt --out experiments/ebm_v2/results/val_scores.json

The val split holds scenes whose target is one of the 15 % of training objects held out of training (never YCB).
Its rows are scored twice: all of them, and only the on-policy rows (the grasps v1 + centring would have executed,
labelled by the full executor), which v2 was not trained on (only the train objects' mined rows were). On those,
"top-1 SR" is the success rate of the on-policy row each model ranks first in each scene: would the model have
picked a better grasp among the ones v1 proposed?
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch


def _ece(p: np.ndarray, y: np.ndarray, bins: int = 15) -> float:
    edges = np.linspace(0, 1, bins + 1)
    idx = np.clip(np.digitize(p, edges) - 1, 0, bins - 1)
    return float(sum(abs(p[idx == b].mean() - y[idx == b].mean()) * (idx == b).mean() for b in range(bins) if (idx == b).any()))


def score(model_path: str, data: str) -> dict:
    from activegrasp_env.grasp_data.scene_record import SOURCES
    from policies.grasping.dataset import GraspDataset
    from policies.grasping.ebm import se3
    from policies.grasping.ebm.losses import exact_ap, sigma_of
    from policies.grasping.ebm.policy import load_model

    model = load_model(model_path)
    ds = GraspDataset(data, "val")
    code = SOURCES.index("on_policy")
    ps, ys, on, top = [], [], [], []
    sigma = float(sigma_of(0.005))
    with torch.no_grad():
        for i in range(len(ds)):
            it = ds[i]
            T, w = se3.rows_to_poses(it["grasps"][None])
            scene = model.encode(it["points"][None])
            p = model.calibrated_log_probs(scene, T, w, sigma)[0][0].exp().numpy()
            y = it["success"].numpy().astype(bool)
            m = it["source"].numpy() == code
            ps.append(p), ys.append(y), on.append(m)
            if m.any():
                top.append(bool(y[m][np.argmax(p[m])]))
    p, y, m = np.concatenate(ps), np.concatenate(ys), np.concatenate(on)
    ap = lambda s, t: exact_ap(torch.as_tensor(s), torch.as_tensor(t))
    return {"model": model_path, "scenes": len(ds), "grasps": int(len(y)), "ap": round(ap(p, y), 4),
            "ece": round(_ece(p, y), 4), "on_policy_grasps": int(m.sum()), "on_policy_success": round(float(y[m].mean()), 4),
            "on_policy_ap": round(ap(p[m], y[m]), 4), "on_policy_ece": round(_ece(p[m], y[m]), 4),
            "on_policy_scenes": len(top), "on_policy_top1_sr": round(float(np.mean(top)), 4)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.ebm_v2.val_scores", description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="data/grasps/train_r1")
    ap.add_argument("--models", nargs="+", default=["v1=assets/models/ebm.pt", "v2=assets/models/ebm_v2.pt"])
    ap.add_argument("--out", default="experiments/ebm_v2/results/val_scores.json")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    res = {}
    for spec in a.models:
        name, _, path = spec.partition("=")
        res[name] = score(path, a.data)
        print(name, json.dumps(res[name]))
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
