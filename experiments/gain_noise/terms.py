"""Where ActiveGrasp's gradient noise comes from (issue 30): the two terms of grad_eta = E[grad h] - Cov(h, grad E)
(the pathwise term and the covariance, score-function, term), each from two independent grasp batches.

    .venv/bin/python -m experiments.gain_noise.terms --episodes 4 --out experiments/gain_noise/results/terms.jsonl

At the first decision of ``ActiveGrasp-YCB-v0`` seeds 0..episodes-1 (the map after the two initial views, as the
``activegrasp`` selector builds it), two batches of ``--grasps`` grasps (seeds 100, 101) are sampled as the
selector samples them; for each, the gradient w.r.t. the means of each term is taken by its own backward pass. A
line per episode records the norms and the cosine between the two batches, term by term and in total.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path


def term_gradients(model, gmap, cfg, seed: int):
    """(pathwise, covariance) gradients w.r.t. the means (N, 3) from one batch, and the batch's mean p_S."""
    import torch

    from policies.grasping.ebm.losses import sigma_of
    from policies.grasping.ebm.sampler import initial_grasps, langevin
    from policies.views.grasp_entropy import bernoulli_entropy
    from policies.views.grasp_information import model_points

    means = gmap.means.detach().to(torch.float32).clone().requires_grad_(True)
    pts, _ = model_points(gmap, cfg.points, means)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        fixed = pts.detach()[None]
        scene0 = model.encode(fixed)
    T = langevin(model, scene0, initial_grasps(fixed, cfg.sampler.num_grasps, cfg.sampler, gen), cfg.sampler, gen)
    scene = model.encode(pts[None])
    width = torch.full(T.shape[:2], cfg.sampler.width)
    sigma = float(sigma_of(cfg.sampler.k_min))
    log_ps, _ = model.log_probs(scene, T, width, sigma)
    p_s = model.calibrated_log_probs(scene, T, width, sigma)[0].exp()[0]
    h = bernoulli_entropy(p_s)
    energy = -cfg.energy_scale * log_ps[0]
    (path,) = torch.autograd.grad(h.mean(), means, retain_graph=True)
    hd = h.detach()
    centred = (hd - hd.mean()) * (len(h) / (len(h) - 1))
    (cov,) = torch.autograd.grad(-(centred * energy).mean(), means)
    return path, cov, float(p_s.mean())


def main(argv: list[str] | None = None) -> int:
    import gymnasium as gym
    import torch

    import activegrasp_env  # noqa: F401
    from policies.views import make_selector

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--grasps", type=int, default=512)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default="experiments/gain_noise/results/terms.jsonl")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)

    def cos(x, y):
        return float(torch.nn.functional.cosine_similarity(x.reshape(1, -1), y.reshape(1, -1))[0])

    env = gym.make("ActiveGrasp-YCB-v0")
    sel = make_selector("activegrasp", threads=a.threads)
    cfg = sel.config.gain
    cfg = dataclasses.replace(cfg, sampler=dataclasses.replace(cfg.sampler, num_grasps=a.grasps))
    try:
        with open(out, "w") as f:
            for ep in range(a.episodes):
                obs, _ = env.reset(seed=ep)
                sel.reset(seed=ep)
                sel.update(obs)
                (pa, ca, _), (pb, cb, p_mean) = (term_gradients(sel.model, sel.mapper.map, cfg, 100 + b) for b in range(2))
                rec = {"episode": ep, "grasps": a.grasps, "cos_pathwise": cos(pa, pb), "cos_covariance": cos(ca, cb),
                       "cos_total": cos(pa + ca, pb + cb), "norm_pathwise": float(0.5 * (pa.norm() + pb.norm())),
                       "norm_covariance": float(0.5 * (ca.norm() + cb.norm())), "mean_p_success": p_mean}
                f.write(json.dumps(rec) + "\n")
                print(rec, flush=True)
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
