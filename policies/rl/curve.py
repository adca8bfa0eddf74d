"""The learning curve of an RL run: episode success (the reward) against env steps, from its ``monitor*.csv``.

::

    python -m policies.rl.curve runs/rl_main            # writes runs/rl_main/learning_curve.png
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np


def episodes(run: str | Path) -> np.ndarray:
    """(E, 2) rows (cumulative env steps at the episode's end, reward), over every sitting of the run in order."""
    run = Path(run)
    files = sorted(run.glob("monitor*.csv"), key=lambda p: (p.name != "monitor.csv", p.name))
    if not files:
        raise FileNotFoundError(f"{run}: no monitor*.csv (is it an 'activegrasp train rl' run directory?)")
    rows = []
    for f in files:
        with open(f) as fh:
            next(fh)  # the '#{...}' header line of SB3's Monitor
            rows += [(int(r["l"]), float(r["r"])) for r in csv.DictReader(fh)]
    if not rows:
        return np.zeros((0, 2))
    a = np.array(rows, dtype=np.float64)
    return np.stack([np.cumsum(a[:, 0]), a[:, 1]], axis=1)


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
    return 0


if __name__ == "__main__":
    sys.exit(main())
