"""Training the grasp energy model (paper Eq. 11-14) on a grasp dataset, resumable, logged.

    activegrasp train ebm --data data/grasps/train --out runs/ebm --minutes 110

Each step draws ``scenes_per_step`` scenes and, per scene, ``grasps_per_scene`` successful and as many failed
grasps (with replacement when a scene has fewer). Losses:

* dual DSM: successes perturbed at k ~ U(k_min, 1) against E_S, failures against E_F (``dual=False``:
  successes only, one energy);
* AP: binned AP of p_S (successes vs failures) and of p_F (failures vs successes) at k < 0.01;
* SDF: L1 on the scene's SDF samples;

total = (L+ + L-) / 2 + ``ap_weight`` L_ap + ``sdf_weight`` L_sdf, Adam. Checkpoints (model, optimiser, step,
RNG state, training wall time over all sittings) are written atomically every ``checkpoint_every`` steps and at the end; a rerun with the same
``--out`` resumes from the last one. ``log.csv`` gets one row per ``log_every`` steps.

``--init MODEL`` starts a new run from a model's weights (an exported file such as
``assets/models/ebm_uncalibrated.pt``, or a run's ``checkpoint.pt``) instead of a random initialisation: the
network size is the model's, the optimiser and the step count start afresh, and the checkpoint's ``meta`` records
the model's file, SHA-256, steps and training wall time, so the total compute stays stated.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from .checkpoint import load_checkpoint, save_checkpoint
from .losses import AP_MAX_K, binned_ap, dsm_loss, perturb, sdf_loss, sigma_of
from .model import GraspEnergyModel
from .network import NetworkConfig
from . import se3


@dataclass(frozen=True)
class TrainConfig:
    """Training settings; the ablation flags reproduce the paper's rows."""

    network: NetworkConfig = field(default_factory=NetworkConfig)
    scenes_per_step: int = 8
    grasps_per_scene: int = 16
    """Successes and failures drawn per scene and step (each)."""
    lr: float = 1e-3
    k_min: float = 0.005
    """Smallest diffusion time drawn for DSM."""
    translation_scale: float = 0.1
    """Metres per unit of the twist's translation part (noise of one sigma moves 0.1 sigma m and turns sigma rad)."""
    ap_weight: float = 1.0
    sdf_weight: float = 0.1
    sdf_points: int = 128
    """SDF samples per scene and step."""
    use_scene: bool = True
    """False: the background points are dropped (the target's points fill the input): the '+ scene' ablation."""
    dual: bool = True
    """False: successes only, one energy (SE(3)-DiffusionFields style)."""
    use_ap: bool = True
    learn_temperature: bool = True
    seed: int = 0
    checkpoint_every: int = 200
    log_every: int = 20


def _draw(idx: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.choice(idx, size=n, replace=len(idx) < n)


def make_batch(items: list[dict], cfg: TrainConfig, rng: np.random.Generator) -> dict:
    """Stack a training batch: points, positive / negative grasp poses (with masks), SDF samples."""
    pts, pos, neg, pmask, nmask, sq, sv = [], [], [], [], [], [], []
    G = cfg.grasps_per_scene
    for it in items:
        p = it["points"].clone()
        if not cfg.use_scene:
            tgt = p[:512]
            p = torch.cat([tgt, tgt], 0)  # all target
        pts.append(p)
        succ = it["success"].numpy()
        rows = it["grasps"]
        for want, out, mask in ((True, pos, pmask), (False, neg, nmask)):
            idx = np.nonzero(succ == want)[0]
            if len(idx) == 0:
                out.append(torch.zeros(G, 8))
                out[-1][:, 6] = 1.0
                mask.append(torch.zeros(G, dtype=torch.bool))
            else:
                out.append(rows[_draw(idx, G, rng)])
                mask.append(torch.ones(G, dtype=torch.bool))
        k = rng.choice(len(it["sdf"]), size=min(cfg.sdf_points, len(it["sdf"])), replace=False)
        sq.append(it["sdf_points"][k])
        sv.append(it["sdf"][k])
    return {"points": torch.stack(pts), "pos": torch.stack(pos), "neg": torch.stack(neg), "pos_mask": torch.stack(pmask),
            "neg_mask": torch.stack(nmask), "sdf_points": torch.stack(sq), "sdf": torch.stack(sv)}


def losses(model: GraspEnergyModel, batch: dict, cfg: TrainConfig, gen: torch.Generator) -> dict:
    """All loss terms of one batch (tensors) and the total."""
    scene = model.encode(batch["points"])
    out = {}
    Tp, wp = se3.rows_to_poses(batch["pos"])
    Tn, wn = se3.rows_to_poses(batch["neg"])
    terms = []
    for which, T, w, mask in ((0, Tp, wp, batch["pos_mask"]), (1, Tn, wn, batch["neg_mask"])):
        if which == 1 and not cfg.dual:
            continue
        k = cfg.k_min + (1 - cfg.k_min) * torch.rand(T.shape[:2], generator=gen)
        sig = sigma_of(k)
        Tt, eps = perturb(T, sig, cfg.translation_scale, gen)
        _, g = model.energy_and_grad(scene, Tt, w, sig, which, cfg.translation_scale, create_graph=True)
        terms.append(dsm_loss(g, eps, sig, mask))
    out["dsm_pos"] = terms[0]
    out["dsm_neg"] = terms[1] if len(terms) > 1 else torch.zeros(())
    total = sum(terms) / len(terms)
    if cfg.use_ap and cfg.dual:
        k = AP_MAX_K * torch.rand((), generator=gen)
        sig = sigma_of(k)
        T = torch.cat([Tp, Tn], 1)
        w = torch.cat([wp, wn], 1)
        pS, pF = model.probabilities(scene, T, w, sig)
        valid = torch.cat([batch["pos_mask"], batch["neg_mask"]], 1)
        label = torch.cat([torch.ones_like(batch["pos_mask"]), torch.zeros_like(batch["neg_mask"])], 1)
        ap_s = binned_ap(pS[valid], label[valid])
        ap_f = binned_ap(pF[valid], ~label[valid])
        out["ap_s"], out["ap_f"] = ap_s.detach(), ap_f.detach()
        out["ap"] = (2 - ap_s - ap_f) / 2
        total = total + cfg.ap_weight * out["ap"]
    if cfg.sdf_weight > 0:
        out["sdf"] = sdf_loss(model.net.sdf(scene, batch["sdf_points"]), batch["sdf"])
        total = total + cfg.sdf_weight * out["sdf"]
    out["total"] = total
    return out


def init_network(init: str | os.PathLike) -> NetworkConfig:
    """The network config of the model ``--init`` starts from."""
    from .checkpoint import read_checkpoint

    return NetworkConfig(**read_checkpoint(init)["network_config"])


def init_record(init: str | os.PathLike) -> dict:
    """What a run started from ``init`` records of it: file, SHA-256, its steps and training wall time."""
    from .checkpoint import file_sha256, read_checkpoint

    state = read_checkpoint(init)
    meta = state.get("meta") if isinstance(state.get("meta"), dict) else {}
    wall = state.get("train_wall_s", meta.get("train_wall_s"))
    return {"path": str(init), "sha256": file_sha256(init), "step": int(state["step"]),
            "train_wall_s": float(wall) if isinstance(wall, (int, float)) else None,
            "data": meta.get("data"), "init": meta.get("init")}


def data_record(data) -> "str | list[str]":
    """How a run records its data: the directory, or the list of directories joined."""
    if isinstance(data, (str, os.PathLike)):
        return str(data)
    data = [str(d) for d in data]
    return data[0] if len(data) == 1 else data


def train(data: "str | os.PathLike | Sequence[str | os.PathLike]", out: str | os.PathLike, cfg: TrainConfig = TrainConfig(), minutes: float | None = None,
          steps: int | None = None, device: str = "cpu", progress: bool = True, threads: int | None = None,
          init: str | os.PathLike | None = None) -> Path:
    """Train (or resume) a model into ``out``; stops after ``steps`` total steps or ``minutes`` of this run.
    ``data``: a dataset directory, or several whose train splits are joined (:func:`~policies.grasping.dataset.open_split`).
    ``init``: a model file whose weights a new run starts from (its network config must be ``cfg.network``)."""
    from tqdm import tqdm

    from ..dataset import open_split

    if steps is None and minutes is None:
        raise ValueError("give steps or minutes")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if threads:
        torch.set_num_threads(threads)
    ds = open_split(data, "train")
    data = data_record(data)
    if len(ds) == 0:
        raise ValueError(f"{data}: the train split is empty")
    items = [ds[i] for i in range(len(ds))]
    torch.manual_seed(cfg.seed)
    model = GraspEnergyModel(cfg.network, cfg.learn_temperature, cfg.dual).to(device)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=cfg.lr)
    ck = out / "checkpoint.pt"
    step, rng, gen = 0, np.random.default_rng(cfg.seed), torch.Generator().manual_seed(cfg.seed)
    started_from = None
    if init is not None:
        started_from = init_record(init)
        cfg_file = out / "config.json"
        if ck.exists():
            old = json.loads(cfg_file.read_text()).get("init") if cfg_file.exists() else None
            if not old or old.get("sha256") != started_from["sha256"]:
                raise ValueError(f"{out} holds a run that did not start from {init}: use another --out, or resume "
                                 "it without --init")
        else:
            load_checkpoint(init, model, expect_config=asdict(cfg.network))
    elif ck.exists() and (out / "config.json").exists():
        started_from = json.loads((out / "config.json").read_text()).get("init")
    (out / "config.json").write_text(json.dumps({"train": asdict(cfg), "data": data, "init": started_from},
                                                indent=1) + "\n")
    prior_wall = 0.0
    if ck.exists():
        state = load_checkpoint(ck, model, expect_config=asdict(cfg.network))
        opt.load_state_dict(state["optimizer"])
        step = int(state["step"])
        prior_wall = float(state.get("train_wall_s", 0.0))
        rng.bit_generator.state = json.loads(state["numpy_rng"])
        gen.set_state(state["torch_rng"])
    log_path = out / "log.csv"
    new_log = not log_path.exists()
    log = open(log_path, "a", newline="")
    writer = csv.writer(log)
    if new_log:
        writer.writerow(["step", "seconds", "total", "dsm_pos", "dsm_neg", "ap", "ap_s", "ap_f", "sdf", "temperature"])
    t0 = time.perf_counter()
    bar = tqdm(total=steps, initial=step, desc="ebm", unit="step", disable=not progress, dynamic_ncols=True)

    def save() -> None:
        save_checkpoint(ck, model, asdict(cfg.network), step, train_wall_s=prior_wall + time.perf_counter() - t0,
                        optimizer=opt.state_dict(),
                        numpy_rng=json.dumps(rng.bit_generator.state), torch_rng=gen.get_state(),
                        meta={"train": asdict(cfg), "data": data, "train_scenes": len(ds), "init": started_from})

    try:
        while True:
            if steps is not None and step >= steps:
                break
            if minutes is not None and time.perf_counter() - t0 > 60 * minutes:
                break
            pick = rng.choice(len(items), size=cfg.scenes_per_step, replace=len(items) < cfg.scenes_per_step)
            batch = make_batch([items[i] for i in pick], cfg, rng)
            batch = {k: v.to(device) for k, v in batch.items()}
            terms = losses(model, batch, cfg, gen)
            opt.zero_grad()
            terms["total"].backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            step += 1
            bar.update(1)
            if step % cfg.log_every == 0:
                row = [step, round(time.perf_counter() - t0, 1)] + [float(terms.get(k, torch.tensor(float("nan"))).detach()) for k in
                                                                    ("total", "dsm_pos", "dsm_neg", "ap", "ap_s", "ap_f", "sdf")]
                row.append(float(model.temperature.detach()))
                writer.writerow(row)
                log.flush()
                bar.set_postfix(loss=f"{row[2]:.3f}", ap_s=f"{row[6]:.3f}", T=f"{row[-1]:.3f}")
            if step % cfg.checkpoint_every == 0:
                save()
    finally:
        bar.close()
        log.close()
    save()
    return ck


def main(argv: list[str] | None = None) -> int:
    """``activegrasp train ebm``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog="activegrasp train ebm", description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, nargs="+", help="dataset directory (activegrasp data generate); several "
                                                             "are joined (the same label codes, and the same validation split on the objects they share)")
    ap.add_argument("--out", required=True, help="run directory (created; reused to resume)")
    ap.add_argument("--minutes", type=float, help="stop after this many minutes of this run")
    ap.add_argument("--steps", type=int, help="stop at this many total steps")
    ap.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    ap.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--channels", type=int, default=None, help=f"VN channels (default {NetworkConfig.channels}; with --init the model's)")
    ap.add_argument("--hidden", type=int, default=None, help=f"hidden width (default {NetworkConfig.hidden}; with --init the model's)")
    ap.add_argument("--init", default=None, help="start a new run from this model's weights (an exported model file or "
                                                 "a run's checkpoint.pt); the optimiser starts afresh")
    ap.add_argument("--no-scene", action="store_true", help="ablation: target points only")
    ap.add_argument("--no-failures", action="store_true", help="ablation: successes only, one energy")
    ap.add_argument("--no-ap", action="store_true", help="ablation: no AP loss")
    ap.add_argument("--fixed-temperature", action="store_true", help="ablation: temperature frozen at 1")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    try:
        if a.init is not None:
            net = init_network(a.init)
            for name in ("channels", "hidden"):
                given = getattr(a, name)
                if given is not None and given != getattr(net, name):
                    raise ValueError(f"--{name} {given} differs from the --init model's {getattr(net, name)}; leave it out")
        else:
            net = NetworkConfig(**{k: v for k, v in (("channels", a.channels), ("hidden", a.hidden)) if v is not None})
        cfg = TrainConfig(network=net, seed=a.seed, use_scene=not a.no_scene, dual=not a.no_failures, use_ap=not a.no_ap,
                          learn_temperature=not a.fixed_temperature)
        ck = train(a.data, a.out, cfg, a.minutes, a.steps, a.device, not a.no_progress, a.threads, init=a.init)
    except (ValueError, FileNotFoundError) as e:
        print(f"activegrasp train ebm: {e}", file=sys.stderr)
        return 2
    print(f"checkpoint: {ck}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
