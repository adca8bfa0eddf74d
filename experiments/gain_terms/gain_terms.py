"""What drives the ActiveGrasp information gain on real scenes (``python -m experiments.gain_terms``).

The gain of candidate x is a sum of two terms (:mod:`policies.views.grasp_information`),

    I(x) = 1/2 sum_j grad_eta_j^2 r_j(x)  +  1/2 lambda sum_j r_j(x),    r_j(x) = 1 / H_D,j - 1 / (H_D,j + H_x,j),

the **grasp term** (the parameters the grasp entropy depends on, the means of the Gaussians the model reads)
and the **lambda term** (every parameter alike: an uncertainty-reduction score like FisherRF's, with depth).
If the lambda term dominates, ActiveGrasp ranks the candidates like a map-uncertainty selector and the grasp
model has little say. This script measures it at the decisions of seeded ``ActiveGrasp-YCB-v0`` episodes
(the ActiveGrasp selector picks the views, as in the benchmark): per decision, the grasp term's share of the
best candidate's gain and of the gain summed over candidates, the Spearman rank correlation of I(x) with the
lambda term alone and with FisherRF's score on the same map, whether the best candidate is the same, the
share of |grad_eta|^2 on the target's Gaussians (semantic probability > 0.5), which parameters make up the
lambda term, and how the ranking changes when the lambda term runs over the means only (the
``lambda_parameters`` option of :class:`~policies.views.grasp_information.GainConfig`).

    python -m experiments.gain_terms --episodes 5 --seed 0
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation (average ranks for ties)."""
    from scipy.stats import spearmanr

    return float(spearmanr(a, b).statistic)


def decision_terms(selector, observation: dict, seed: int) -> dict:
    """The two terms of I(x) and FisherRF's score at one decision (the selector's map updated first)."""
    import torch

    from policies.perception.gaussian_map.config import FisherConfig
    from policies.perception.gaussian_map.fisher import candidate_fisher
    from policies.perception.gaussian_map.fisher import information_gain as fisherrf_gain
    from policies.perception.gaussian_map.fisher import training_precision
    from policies.views.base import available
    from policies.views.episode_map import intrinsics_from_observation
    from policies.perception.gaussian_map.gaussians import PARAM_NAMES
    from policies.views.grasp_information import entropy_gradient, information_gain

    selector.update(observation)
    gmap, cfg = selector.mapper.map, selector.config.gain
    rcfg = selector.config.map.render
    mask = available(observation)
    poses = np.asarray(observation["candidate_poses"], dtype=np.float64)[mask]
    k = intrinsics_from_observation(observation)
    grad, info = entropy_gradient(selector.model, gmap, cfg, seed)
    with torch.no_grad():
        hd = training_precision(gmap, selector.mapper.taken_views, cfg.fisher, rcfg)
        hx = candidate_fisher(gmap, poses, k, cfg.fisher, rcfg)
        zero = torch.zeros_like(grad)
        grasp_term = information_gain(hx, hd, grad, 0.0).double().numpy()
        lam_by_param = {n: information_gain({n: hx[n]}, hd, zero, cfg.hessian_lambda).double().numpy()
                        for n in PARAM_NAMES if n in hx}
        lam_term = sum(lam_by_param.values())
        frf = FisherConfig.fisherrf()
        fisherrf = fisherrf_gain(candidate_fisher(gmap, poses, k, frf, rcfg),
                                 training_precision(gmap, selector.mapper.taken_views, frf, rcfg)).double().numpy()
        target = (gmap.semantic_probs.detach() > 0.5).double().numpy()
    g2 = (grad.double() ** 2).sum(1).numpy()
    total = grasp_term + lam_term
    best = int(np.argmax(total))
    means_only = grasp_term + lam_by_param["means"]  # GainConfig(lambda_parameters=("means",))
    return {
        **{f"lambda_share_{n}": float(v[best] / lam_term[best]) for n, v in lam_by_param.items()},
        "rho_means_only": spearman(total, means_only),
        "same_best_as_means_only": bool(np.argmax(means_only) == best),
        "means_only_grasp_share_best": float(grasp_term[int(np.argmax(means_only))] / means_only.max()),
        "candidates": int(mask.sum()),
        "eta": info["eta"],
        "grasp_share_best": float(grasp_term[best] / total[best]),
        "grasp_share_sum": float(grasp_term.sum() / total.sum()),
        "rho_lambda": spearman(total, lam_term),
        "rho_fisherrf": spearman(total, fisherrf),
        "same_best_as_lambda": bool(np.argmax(lam_term) == best),
        "same_best_as_fisherrf": bool(np.argmax(fisherrf) == best),
        "grad_on_target": float((g2 * target).sum() / max(g2.sum(), 1e-300)),
        "choice": int(np.flatnonzero(mask)[best]),
    }


def run(episodes: int, seed: int, log=print) -> list[dict]:
    """Per decision of ``episodes`` seeded YCB episodes, the terms (the ActiveGrasp choice is then taken)."""
    import gymnasium as gym

    import activegrasp_env  # noqa: F401
    from policies.views import make_selector

    sel = make_selector("activegrasp-eq9")
    env = gym.make("ActiveGrasp-YCB-v0")
    out = []
    try:
        for e in range(episodes):
            obs, info = env.reset(seed=seed + e)
            sel.reset(seed=seed + e)
            d = 0
            while obs["views_left"] > 0 and obs["candidate_mask"].any():
                t = time.perf_counter()
                r = decision_terms(sel, obs, (seed + e) * 1000 + d)
                r.update(episode=seed + e, decision=d, target=info["target_name"], seconds=time.perf_counter() - t)
                out.append(r)
                log(f"episode {seed + e} ({info['target_name']}) decision {d}: grasp term {r['grasp_share_best']:.1%} of the "
                    f"best gain, rho(I, lambda term) {r['rho_lambda']:+.3f}, rho(I, FisherRF) {r['rho_fisherrf']:+.3f} "
                    f"({r['seconds']:.0f} s)")
                obs, *_ = env.step((0, r["choice"]))
                d += 1
    finally:
        env.close()
    return out


def format_report(rows: list[dict]) -> str:
    """Medians (and ranges) over the decisions."""
    def med(key):
        v = [r[key] for r in rows]
        return f"{statistics.median(v):.3f} ({min(v):.3f} to {max(v):.3f})"

    n = len(rows)
    return "\n".join([
        f"{n} decisions of {len({r['episode'] for r in rows})} ActiveGrasp-YCB-v0 episodes; median (min to max):",
        f"- grasp term's share of the best candidate's gain: {med('grasp_share_best')}",
        f"- grasp term's share of the gain summed over candidates: {med('grasp_share_sum')}",
        f"- Spearman rho of I(x) with the lambda term alone: {med('rho_lambda')}",
        f"- Spearman rho of I(x) with FisherRF's score on the same map: {med('rho_fisherrf')}",
        f"- best candidate the same as the lambda term's: {sum(r['same_best_as_lambda'] for r in rows)}/{n}; "
        f"as FisherRF's: {sum(r['same_best_as_fisherrf'] for r in rows)}/{n}",
        f"- share of |grad_eta|^2 on the target's Gaussians: {med('grad_on_target')}",
        "- the lambda term of the best candidate, by parameter: " + ", ".join(
            f"{k[len('lambda_share_'):]} {med(k)}" for k in rows[0] if k.startswith("lambda_share_")),
        "- with the lambda term on the means only (GainConfig(lambda_parameters=('means',))): grasp term's share of "
        f"the best gain {med('means_only_grasp_share_best')}, Spearman rho with the default I(x) {med('rho_means_only')}, "
        f"same best candidate {sum(r['same_best_as_means_only'] for r in rows)}/{n}",
    ])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    rows = run(a.episodes, a.seed)
    print()
    print(format_report(rows))


if __name__ == "__main__":
    main()
