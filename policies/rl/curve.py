"""The learning curve of an RL run: episode success (the reward) against env steps, from its ``monitor*.csv``,
and the throughput of each sitting (one monitor file per sitting).

::

    python -m policies.rl.curve runs/rl_main            # writes runs/rl_main/learning_curve.png, prints the sittings
    activegrasp train rl-curve runs/rl_main             # the same

A sitting killed between two saves of ``agent.zip`` leaves in its monitor file the episodes of the steps after
the last save (fewer than one rollout), which the next sitting runs again; the curve counts them, so its step
axis can run a little ahead of ``agent.json``'s ``num_timesteps``.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np


def monitor_files(run: str | Path) -> list[Path]:
    """The run's monitor files in sitting order (``monitor.csv``, then ``monitor_resume<unix time>.csv``)."""
    run = Path(run)
    files = sorted(run.glob("monitor*.csv"), key=lambda p: (p.name != "monitor.csv", len(p.name), p.name))
    if not files:
        raise FileNotFoundError(f"{run}: no monitor*.csv (is it an 'activegrasp train rl' run directory?)")
    return files


def _read_monitor(path: Path) -> list[dict]:
    with open(path) as fh:
        next(fh)  # the '#{...}' header line of SB3's Monitor
        return list(csv.DictReader(fh))


def episodes(run: str | Path) -> np.ndarray:
    """(E, 2) rows (cumulative env steps at the episode's end, reward), over every sitting of the run in order."""
    rows = []
    for f in monitor_files(run):
        rows += [(int(r["l"]), float(r["r"])) for r in _read_monitor(f)]
    if not rows:
        return np.zeros((0, 2))
    a = np.array(rows, dtype=np.float64)
    return np.stack([np.cumsum(a[:, 0]), a[:, 1]], axis=1)


def sittings(run: str | Path) -> list[dict]:
    """Per sitting (monitor file): episodes, env steps, wall seconds (to its last finished episode), steps/s,
    success rate, and the workers and start step from ``sittings.jsonl`` where the run has one."""
    run = Path(run)
    log = []
    if (run / "sittings.jsonl").exists():
        log = [json.loads(line) for line in (run / "sittings.jsonl").read_text().splitlines() if line.strip()]
    out = []
    for i, f in enumerate(monitor_files(run)):
        rows = _read_monitor(f)
        steps = sum(int(r["l"]) for r in rows)
        wall = float(rows[-1]["t"]) if rows else 0.0
        d = {"file": f.name, "episodes": len(rows), "steps": steps, "wall_s": round(wall, 1),
             "steps_per_s": round(steps / wall, 3) if wall > 0 else None,
             "success": round(sum(float(r["r"]) for r in rows) / len(rows), 3) if rows else None}
        if i < len(log):
            d.update(workers=log[i].get("workers"), start_steps=log[i].get("start_steps"))
        out.append(d)
    return out


def format_sittings(rows: list[dict]) -> str:
    """A Markdown table of :func:`sittings`."""
    lines = ["| sitting | workers | from step | episodes | steps | wall time | steps/s | success |",
             "|---|---|---|---|---|---|---|---|"]
    for i, r in enumerate(rows):
        lines.append(f"| {i + 1} ({r['file']}) | {r.get('workers', '?')} | {r.get('start_steps', '?')} | {r['episodes']} "
                     f"| {r['steps']} | {r['wall_s'] / 60:.1f} min | {r['steps_per_s']} | {r['success']} |")
    return "\n".join(lines)


def plot(run: str | Path, window: int = 100, out: str | Path | None = None) -> Path:
    """Write the learning curve PNG (moving mean success over ``window`` episodes); returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run)
    ep = episodes(run)
    out = Path(out) if out else run / "learning_curve.png"
    fig, ax = plt.subplots(figsize=(6, 3.2), dpi=110)
    if len(ep):
        w = min(window, len(ep))
        mean = np.convolve(ep[:, 1], np.ones(w) / w, mode="valid")
        ax.plot(ep[w - 1:, 0], mean, color="C0", label=f"success rate (mean of {w} episodes)")
        ax.scatter(ep[:, 0], ep[:, 1], s=2, color="C0", alpha=0.15)
        starts = np.cumsum([0] + [r["steps"] for r in sittings(run)])[1:-1]
        for k, x in enumerate(starts):  # where each resumed sitting began
            ax.axvline(x, color="0.5", lw=0.8, ls="--", label="resumed" if k == 0 else None)
    ax.set_xlabel("env steps")
    ax.set_ylabel("episode success")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(f"{run.name}: {len(ep)} episodes")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run directory of activegrasp train rl")
    ap.add_argument("--window", type=int, default=100)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    print(plot(a.run, a.window, a.out))
    print(format_sittings(sittings(a.run)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
