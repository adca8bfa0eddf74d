"""``activegrasp``: the one console script, a front door to the project's long jobs.

Each subcommand hands its remaining arguments to a module's ``main(argv)``, so ``activegrasp X ...`` and
``python -m MODULE ...`` are the same command (``activegrasp X --help`` shows its options)::

    activegrasp download ycb --dir ~/ycb      # fetch and sha256-check the YCB files
    activegrasp verify ycb --dir ~/ycb        # check a local copy against the manifest
    activegrasp demo --out out/demo           # a few env episodes and the view sheet
    activegrasp bench world|env|map|views|sampler|rl|energy|reach   # speed and reachability scripts
    activegrasp scenes                        # regenerate the fixed benchmark scene files
    activegrasp replay --protocol P --method M --trial N --out trial.mp4   # a video of one recorded trial
    activegrasp data generate --out D --scenes N --workers W --seed S   # labelled grasp data
    activegrasp data mine --data D --out D2 --policy ebm-centred        # + the grasps a policy would execute
    activegrasp train ebm --data D --out RUN --minutes M                # the energy-based grasp model
    activegrasp train export --run RUN --out assets/models/ebm.pt         # ship a trained model
    activegrasp train rl --env ActiveGrasp-Procedural-v0 --steps N --out RUN  # an RL view-selection agent
    activegrasp train bandit --table results/tables/train --out RUN          # one fitted to a view-outcome table
    activegrasp objects procedural-list       # regenerate the procedural object list

Modules are imported only when their subcommand runs, so ``activegrasp --help`` is instant.
"""
from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
from pathlib import Path

from activegrasp_env.naming import did_you_mean

COMMANDS: dict[str, tuple[str, tuple[str, ...], str]] = {
    "download": ("activegrasp_env.assets", ("download",), "fetch and sha256-check object files (ycb)"),
    "verify": ("activegrasp_env.assets", ("verify",), "check a local copy of the object files"),
    "demo": ("benchmarks.demo", (), "run a few env episodes and write the view sheet"),
    "scenes": ("benchmarks.make_scenes", (), "regenerate the fixed benchmark scene files"),
    "replay": ("benchmarks.replay", (), "a video (.mp4 or .gif) of one trial: its views and its grasp"),
}
"""subcommand -> (module, arguments put before the user's, help)."""

GROUPS: dict[str, dict[str, tuple]] = {
    "data": {
        "generate": ("activegrasp_env.grasp_data.generate", "make or complete a labelled grasp dataset", ("generate",)),
        "info": ("activegrasp_env.grasp_data.generate", "summarise a grasp dataset", ("info",)),
        "mine": ("benchmarks.mine_grasps", "on-policy hard negatives: label the grasps a policy would execute"),
    },
    "bench": {
        "world": ("benchmarks.speed.world", "speed of the simulated world"),
        "env": ("benchmarks.speed.env", "speed of the Gymnasium env (reset, view step, episode)"),
        "map": ("benchmarks.speed.map", "speed and quality of the Gaussian map and its Fisher"),
        "reach": ("benchmarks.speed.reachability", "reachable candidate views, camera roll fixed vs free"),
        "views": ("benchmarks.speed.views", "decision time of every view selector, by phase"),
        "sampler": ("benchmarks.speed.sampler", "Langevin sampler settings: decision time against sample quality"),
        "energy": ("benchmarks.speed.energy_eval", "cost of one grasp-model evaluation by network size"),
        "run": ("benchmarks.runner", "run a benchmark protocol (quick, paper100, paper400) for some methods, resumable"),
        "report": ("benchmarks.report", "tables, plots and the leaderboard of benchmark results"),
        "table": ("benchmarks.view_table_cli", "the view-outcome table of a protocol: every trial, K views x R grasp seeds"),
        "rl": ("benchmarks.speed.rl", "RL training steps per second with 1 and 2 env workers"),
    },
    "train": {
        "ebm": ("policies.grasping.ebm.training", "train the energy-based grasp model on a grasp dataset"),
        "export": ("policies.grasping.ebm.export", "export a training run as a shippable model file"),
        "rl": ("policies.rl.training", "train a MaskablePPO view-selection agent (resumable)"),
        "rl-curve": ("policies.rl.curve", "the learning curve PNG of an RL run"),
        "bandit": ("benchmarks.table_bandit", "an RL view-selection agent fitted to a view-outcome table's outcomes"),
    },
    "objects": {
        "procedural-list": ("activegrasp_env.objects.procedural_list", "regenerate the procedural object list"),
    },
}
"""subcommand -> {sub-subcommand -> (module, help[, arguments put before the user's])}."""

MOVED: dict[tuple[str, str], str] = {
    ("bench", "grasps"): "experiments.grasp_compare",
    ("bench", "ebm"): "experiments.ebm_eval",
}
"""Deprecated in 0.2, removed in 0.3: subcommands whose modules moved to the lab notebook (``experiments/``, not
installed). From a checkout they still run (``python -m`` with the checkout on the path), with a warning."""


def _run(module: str, argv: list[str]) -> int:
    result = importlib.import_module(module).main(argv)
    return int(result or 0)


def _run_moved(module: str, old: str, argv: list[str]) -> int:
    root = Path(__file__).resolve().parents[1]
    if not (root / module.replace(".", "/")).is_dir():
        print(f"{old}: this command moved to the lab notebook; run `python -m {module}` from a checkout of the "
              "project (experiments/ is not installed)", file=sys.stderr)
        return 2
    print(f"warning: `{old}` is deprecated and will be removed in 0.3; run `python -m {module}` from the "
          "checkout instead", file=sys.stderr)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")]))}
    return subprocess.run([sys.executable, "-m", module, *argv], env=env).returncode


def parser() -> argparse.ArgumentParser:
    """The top-level parser (subcommands listed in its help)."""
    ap = argparse.ArgumentParser(prog="activegrasp", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    lines = [f"  {name:<10} {help_}" for name, (_, _, help_) in COMMANDS.items()]
    for group, subs in GROUPS.items():
        lines += [f"  {group + ' ' + sub:<24} {entry[1]}" for sub, entry in subs.items()]
    ap.epilog = "commands:\n" + "\n".join(lines)
    ap.add_argument("command", help="one of: " + ", ".join([*COMMANDS, *GROUPS]))
    ap.add_argument("args", nargs=argparse.REMAINDER, help="arguments of the command (see activegrasp COMMAND --help)")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``activegrasp COMMAND [ARGS...]``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        parser().print_help()
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    if cmd in COMMANDS:
        module, prefix, _ = COMMANDS[cmd]
        return _run(module, [*prefix, *rest])
    if cmd in GROUPS:
        subs = GROUPS[cmd]
        if not rest or rest[0] in ("-h", "--help"):
            print(f"usage: activegrasp {cmd} {{{','.join(subs)}}} [ARGS...]")
            for sub, entry in subs.items():
                print(f"  {sub:<16} {entry[1]}")
            return 0 if rest else 2
        if (cmd, rest[0]) in MOVED:
            return _run_moved(MOVED[cmd, rest[0]], f"activegrasp {cmd} {rest[0]}", rest[1:])
        if rest[0] not in subs:
            print(f"activegrasp {cmd}: unknown {rest[0]!r}{did_you_mean(rest[0], subs)}; choose from {list(subs)}", file=sys.stderr)
            return 2
        entry = subs[rest[0]]
        return _run(entry[0], [*(entry[2] if len(entry) > 2 else ()), *rest[1:]])
    print(f"activegrasp: unknown command {cmd!r}{did_you_mean(cmd, [*COMMANDS, *GROUPS])}; choose from {[*COMMANDS, *GROUPS]}",
          file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
