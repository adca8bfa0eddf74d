"""``activegrasp data mine``: on-policy hard negatives for the grasp model (issue 32), a round at a time.

    activegrasp data mine --data data/grasps/train --out data/grasps/train_r1 --policy ebm-centred --workers 2
    activegrasp train ebm --data data/grasps/train_r1 --out runs/ebm_r1 --minutes 70    # retrain on the round
    activegrasp data mine --data data/grasps/train_r1 --out data/grasps/train_r2 \\
        --policy policies.grasping.ebm.policy:EBMGraspPolicy --checkpoint runs/ebm_r1/export.pt   # the next round

The simulator side is :mod:`activegrasp_env.grasp_data.mining`; this module builds the policy by name (the
registry's names, an import path, and ``--checkpoint`` for a model of your own) and hands it over as the
``propose(views, seed)`` callable. The policy sees only the scene's rendered views, as in the benchmark.
"""
from __future__ import annotations

import argparse
import functools
import sys

from .methods import DEFAULT_GRASP_POLICY


def make_propose(policy: str, checkpoint: str | None, max_grasps: int):
    """The ``propose(views, seed) -> (rows, p_success)`` of a grasp policy built by name (in each worker)."""
    from policies.grasping.registry import make_grasp_policy

    pol = make_grasp_policy(policy, **({"checkpoint": checkpoint} if checkpoint else {}))

    def propose(views, seed):
        return pol.predict(views, max_grasps=max_grasps, seed=seed)

    return propose


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="activegrasp data mine", description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="the dataset to mine (activegrasp data generate, or an earlier round)")
    ap.add_argument("--out", required=True, help="the new dataset (created; reused to resume)")
    ap.add_argument("--policy", default=DEFAULT_GRASP_POLICY,
                    help=f"grasp policy name or import path (default: the benchmark's, {DEFAULT_GRASP_POLICY})")
    ap.add_argument("--checkpoint", default=None, help="model file for the policy (default: the name's own)")
    ap.add_argument("--per-scene", type=int, default=8, help="the policy's first N ranked grasps labelled per scene")
    ap.add_argument("--seed", type=int, default=0, help="seeds the policy per scene")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--scenes", type=int, default=None,
                    help="mine only the shards holding the first N scenes; the others are copied as they are")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    from activegrasp_env.grasp_data.mining import mine
    from policies.grasping.registry import GraspPolicyNotFoundError, check_grasp_policy_name, required_file

    try:
        check_grasp_policy_name(a.policy)
        if a.per_scene < 1:
            raise ValueError(f"--per-scene must be >= 1, got {a.per_scene}")
        ckpt = a.checkpoint or (str(required_file(a.policy)) if required_file(a.policy) else None)
        m = mine(a.data, a.out, functools.partial(make_propose, a.policy, a.checkpoint, a.per_scene), a.policy,
                 checkpoint=ckpt, per_scene=a.per_scene, seed=a.seed, workers=a.workers, progress=not a.no_progress, scenes=a.scenes)
    except (GraspPolicyNotFoundError, ValueError, FileNotFoundError) as e:
        print(f"activegrasp data mine: {e}", file=sys.stderr)
        return 2
    t = m["totals"]
    print(f"{a.out}: {t['scenes']} scenes, {t['grasps']} grasps ({t['mined']} mined), success ratio "
          f"{t['successes'] / max(t['grasps'], 1):.3f}; this run mined {m['run']['shards']} shards in "
          f"{m['run']['seconds']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
