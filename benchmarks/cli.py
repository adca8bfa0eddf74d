"""``activegrasp``: the one console script, a front door to the project's long jobs.

Each subcommand hands its remaining arguments to a module's ``main(argv)``, so ``activegrasp X ...`` and
``python -m MODULE ...`` are the same command (``activegrasp X --help`` shows its options)::

    activegrasp download ycb --dir ~/ycb      # fetch and sha256-check the YCB files
    activegrasp verify ycb --dir ~/ycb        # check a local copy against the manifest
    activegrasp demo --out out/demo           # a few env episodes and the view sheet
    activegrasp bench world|env|map|reach     # the speed and reachability benchmarks
    activegrasp scenes                        # regenerate the fixed benchmark scene files
    activegrasp data generate --out D --scenes N --workers W --seed S   # labelled grasp data
    activegrasp train ebm --data D --out RUN --minutes M                # the energy-based grasp model
    activegrasp train export --run RUN --out assets/models/ebm.pt         # ship a trained model
    activegrasp train rl --env ActiveGrasp-Procedural-v0 --steps N --out RUN  # an RL view-selection agent
    activegrasp objects procedural-list       # regenerate the procedural object list

Modules are imported only when their subcommand runs, so ``activegrasp --help`` is instant.
"""
from __future__ import annotations

import argparse
import difflib
import importlib
import sys

COMMANDS: dict[str, tuple[str, tuple[str, ...], str]] = {
    "download": ("activegrasp_env.assets", ("download",), "fetch and sha256-check object files (ycb)"),
    "verify": ("activegrasp_env.assets", ("verify",), "check a local copy of the object files"),
    "demo": ("benchmarks.demo", (), "run a few env episodes and write the view sheet"),
    "scenes": ("benchmarks.make_scenes", (), "regenerate the fixed benchmark scene files"),
    "data": ("activegrasp_env.grasp_data.generate", (), "labelled grasp datasets: data generate|info"),
}
"""subcommand -> (module, arguments put before the user's, help)."""

GROUPS: dict[str, dict[str, tuple[str, str]]] = {
    "bench": {
        "world": ("benchmarks.world_speed", "speed of the simulated world"),
        "env": ("benchmarks.env_speed", "speed of the Gymnasium env (reset, view step, episode)"),
        "map": ("benchmarks.map_speed", "speed and quality of the Gaussian map and its Fisher"),
        "reach": ("benchmarks.reachability", "reachable candidate views, camera roll fixed vs free"),
        "views": ("benchmarks.view_speed", "decision time of every view selector, by phase"),
        "sampler": ("benchmarks.sampler_speed", "Langevin sampler settings: decision time against sample quality"),
        "grasps": ("benchmarks.grasp_compare", "grasp policies side by side in the YCB env (SR, ECE(Bullet))"),
        "ebm": ("benchmarks.ebm_eval", "the grasp model and its ablations on the YCB test split (Tab. 3)"),
        "run": ("benchmarks.runner", "run a benchmark protocol (quick, paper100, paper400) for some methods, resumable"),
        "report": ("benchmarks.report", "tables, plots and the leaderboard of benchmark results"),
        "rl": ("benchmarks.rl_speed", "RL training steps per second with 1 and 2 env workers"),
    },
    "train": {
        "ebm": ("policies.grasping.ebm.training", "train the energy-based grasp model on a grasp dataset"),
        "export": ("policies.grasping.ebm.export", "export a training run as a shippable model file"),
        "rl": ("policies.rl.training", "train a MaskablePPO view-selection agent (resumable)"),
        "rl-curve": ("policies.rl.curve", "the learning curve PNG of an RL run"),
    },
    "objects": {
        "procedural-list": ("activegrasp_env.objects.procedural_list", "regenerate the procedural object list"),
    },
}
"""subcommand -> {sub-subcommand -> (module, help)}."""


def _suggest(word: str, choices: list[str]) -> str:
    close = difflib.get_close_matches(word, choices, n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _run(module: str, argv: list[str]) -> int:
    result = importlib.import_module(module).main(argv)
    return int(result or 0)


def parser() -> argparse.ArgumentParser:
    """The top-level parser (subcommands listed in its help)."""
    ap = argparse.ArgumentParser(prog="activegrasp", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    lines = [f"  {name:<10} {help_}" for name, (_, _, help_) in COMMANDS.items()]
    for group, subs in GROUPS.items():
        lines += [f"  {group + ' ' + sub:<24} {help_}" for sub, (_, help_) in subs.items()]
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
            for sub, (_, help_) in subs.items():
                print(f"  {sub:<16} {help_}")
            return 0 if rest else 2
        if rest[0] not in subs:
            print(f"activegrasp {cmd}: unknown {rest[0]!r}{_suggest(rest[0], list(subs))} choose from {list(subs)}", file=sys.stderr)
            return 2
        return _run(subs[rest[0]][0], rest[1:])
    print(f"activegrasp: unknown command {cmd!r}{_suggest(cmd, [*COMMANDS, *GROUPS])} choose from {[*COMMANDS, *GROUPS]}",
          file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
