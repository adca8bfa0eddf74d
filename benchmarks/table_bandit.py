"""``activegrasp train bandit``: an RL view-selection agent fitted to a view-outcome table's recorded outcomes.

    activegrasp bench table --protocol occluded-train --out results/tables/train --workers 2 --limit 50
    activegrasp train bandit --table results/tables/train --out runs/rl_bandit
    activegrasp train rl --out runs/rl_bandit --steps 2000       # fine-tune on-line, with the settings it keeps

The method is :mod:`policies.rl.bandit` (a one-decision, full-information bandit on the agent's own network);
this module makes its samples: for each table trial, the post-initial-view observation the trial started from
(the protocol's deterministic reset, :func:`benchmarks.view_table_scores.table_observations`), encoded as the
agent sees it, with the table's candidates and their success fractions. The run directory is an ordinary
``train rl`` run: ``rl:RUN`` selects with it, and ``train rl --out RUN --steps N`` fine-tunes it on-line with the
settings of its ``config.json`` (the table's protocol's views, its grasp policy, the protocol's scene pool).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .protocol import ROOT, ProtocolError, load_protocol
from .view_table import load_table
from .view_table_scores import table_observations


def table_samples(table, protocol, image_size: int = 64, progress: bool = True) -> tuple[list, int, int]:
    """(samples, num_candidates, num_slots) of a loaded table: one
    :class:`~policies.rl.bandit.BanditSample` per trial."""
    from tqdm import tqdm

    from policies.rl.bandit import BanditSample
    from policies.rl.view_selection import ObservationEncoder

    samples, k, slots = [], None, None
    for trial, obs in tqdm(table_observations(table, protocol), total=len(table.outcomes), desc="observations",
                           unit="trial", disable=not progress):
        if k is None:
            k, slots = len(obs["candidate_mask"]), len(obs["view_valid"])
        enc = ObservationEncoder(slots, image_size)
        enc.reset(obs["candidate_centre"])
        coded = {key: np.array(v, copy=True) for key, v in enc.encode(obs).items()}
        t = trial.index
        samples.append(BanditSample(coded, np.asarray(table.candidates[t], dtype=np.int64),
                                    table.outcomes[t].mean(axis=1).astype(np.float32), trial.scene))
    return samples, int(k or 0), int(slots or 0)


def main(argv: list[str] | None = None) -> int:
    from policies.rl.bandit import BanditConfig, fit_bandit, plot_curve
    from policies.rl.training import RLTrainConfig

    ap = argparse.ArgumentParser(prog="activegrasp train bandit", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--table", required=True, help="a view-outcome table: a results folder or file of 'bench table'")
    ap.add_argument("--protocol", default=None, help="the table's protocol file (default: the shipped one it names)")
    ap.add_argument("--out", required=True, help="the run directory to write (an ordinary 'train rl' run)")
    ap.add_argument("--scene-pool", default=None,
                    help="the scene pool 'train rl' fine-tunes on (kept in config.json; default: the protocol's "
                         "pool index when it has one, assets/scenes/pool/procedural/<protocol minus -train>.json)")
    d = BanditConfig()
    ap.add_argument("--epochs", type=int, default=d.epochs, help=f"passes over the samples (default {d.epochs})")
    ap.add_argument("--batch-size", type=int, default=d.batch_size, help=f"samples per step (default {d.batch_size})")
    ap.add_argument("--lr", type=float, default=d.learning_rate, help=f"Adam learning rate (default {d.learning_rate})")
    ap.add_argument("--ent-coef", type=float, default=d.ent_coef, help=f"entropy bonus (default {d.ent_coef})")
    ap.add_argument("--val-fraction", type=float, default=d.val_fraction,
                    help=f"scenes held out for the validation curve (default {d.val_fraction})")
    ap.add_argument("--seed", type=int, default=d.seed, help="seeds the split, the weights and the batches")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    try:
        cfg = BanditConfig(epochs=a.epochs, batch_size=a.batch_size, learning_rate=a.lr, ent_coef=a.ent_coef,
                           val_fraction=a.val_fraction, seed=a.seed)
        table = load_table(a.table)
        proto = load_protocol(a.protocol or table.protocol)
        if proto.view_budget != 1:
            raise ValueError(f"protocol {proto.name!r} has a view budget of {proto.view_budget}; the bandit learns "
                             "one decision (view_budget = 1, as occluded and occluded-train)")
        grasp = table.method.split("+", 1)[1]
        pool = a.scene_pool
        if pool is None:
            guess = Path(proto.scene_dir) / f"{proto.name.removesuffix('-train')}.json"
            pool = str(guess) if guess.is_file() else None
        if pool is not None and Path(pool).resolve().is_relative_to(ROOT):
            pool = Path(pool).resolve().relative_to(ROOT).as_posix()  # as a user types it: resumes compare it
        env = {"procedural": "ActiveGrasp-Procedural-v0", "ycb": "ActiveGrasp-YCB-v0"}[proto.object_set]
        train_cfg = RLTrainConfig(env=env, seed=a.seed, num_objects=proto.num_objects, scene_pool=pool,
                                  num_initial_views=int(proto.env.get("num_initial_views", 2)), view_budget=1,
                                  initial_eyes=proto.env.get("initial_eyes"), grasp_policy=grasp)
    except (ValueError, ProtocolError, FileNotFoundError) as e:
        print(f"activegrasp train bandit: error: {e}", file=sys.stderr)
        return 2
    samples, k, slots = table_samples(table, proto, train_cfg.image_size, progress=not a.no_progress)
    source = {"table": str(a.table), "table_method": table.method, "protocol": proto.name, "trials": len(samples)}
    summary = fit_bandit(samples, a.out, train_cfg, cfg, num_candidates=k, num_slots=slots, source=source,
                         progress=not a.no_progress)
    png = plot_curve(a.out)
    print(json.dumps(summary, indent=1))
    print(f"learning curve: {png}; select with rl:{a.out}; fine-tune on-line with: activegrasp train rl --out {a.out} "
          "--steps N")
    return 0


if __name__ == "__main__":
    sys.exit(main())
