"""Export a training run's checkpoint as a shippable model file (``activegrasp train export``).

    activegrasp train export --run runs/ebm_main --out assets/models/ebm.pt --temperature val-fit

The file holds the model's state dict, its network config and a ``meta`` dict (training config, steps, the
run's wall time from ``log.csv``, the data it was trained on, and the temperature): no optimiser state, no
RNG state. ``--temperature trained`` keeps the temperature the training learned; ``val-fit`` replaces it by
the one that minimises the negative log-likelihood of the labels of the dataset's **validation** split (objects
held out of training; never the YCB test split), i.e. temperature scaling on held-out data.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
from pathlib import Path

import torch

from .checkpoint import read_checkpoint, save_checkpoint

TEMPERATURES = ("trained", "val-fit")


def run_wall_seconds(run: Path) -> float:
    """Total training wall time of a run from its ``log.csv``, for checkpoints older than ``train_wall_s`` (the
    ``seconds`` column restarts on every resume; a resume is seen where it decreases)."""
    total, last = 0.0, 0.0
    with open(run / "log.csv", newline="") as f:
        for row in csv.DictReader(f):
            s = float(row["seconds"])
            if s < last:  # a resumed run
                total += last
            last = s
    return total + last


def export(run: str | os.PathLike, out: str | os.PathLike, temperature: str = "trained",
           data: "str | list[str] | None" = None) -> dict:
    """Write the shippable file; returns its ``meta``."""
    from .calibration import fit_temperature, split_logits
    from .policy import load_model

    if temperature not in TEMPERATURES:
        raise ValueError(f"temperature must be one of {list(TEMPERATURES)}, got {temperature!r}")
    run = Path(run)
    ck = run / "checkpoint.pt"
    state = read_checkpoint(ck)
    model = load_model(ck)
    meta = dict(state.get("meta") or {})
    wall = state.get("train_wall_s")  # kept by the trainer across resumes; older runs: from log.csv
    wall = float(wall) if isinstance(wall, (int, float)) else run_wall_seconds(run)
    meta.update(step=int(state["step"]), train_wall_s=round(wall, 1), source=str(ck),
                temperature_trained=float(model.temperature.detach()))
    if temperature == "val-fit":
        from ..dataset import open_split

        ds = open_split(data or meta["data"], "val")
        logits, y = split_logits(model, ds)
        t = fit_temperature(logits, y)
        with torch.no_grad():
            model.log_temperature.fill_(math.log(t))
        meta.update(temperature_source=f"fitted by NLL on the val split of {data or meta['data']} ({len(y)} grasps)")
    else:
        meta.update(temperature_source="learned in training")
    meta["temperature"] = float(model.temperature.detach())
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, model, state["network_config"], state["step"], meta=meta)
    return meta


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="training run directory (activegrasp train ebm --out)")
    ap.add_argument("--out", required=True, help="model file to write (e.g. assets/models/ebm.pt)")
    ap.add_argument("--temperature", choices=TEMPERATURES, default="trained")
    ap.add_argument("--data", default=None, nargs="+", help="dataset(s) for the val fit (default: the run's training data)")
    a = ap.parse_args(argv)
    meta = export(a.run, a.out, a.temperature, a.data)
    size = Path(a.out).stat().st_size / 1e6
    print(f"wrote {a.out} ({size:.2f} MB): step {meta['step']}, {meta['train_wall_s'] / 60:.1f} min of training, "
          f"temperature {meta['temperature']:.3f} ({meta['temperature_source']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
