"""The report's plots of one protocol's records (PNG, matplotlib's Agg backend): SR with its intervals, a
reliability diagram per method with probabilities, and the mean time per stage."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .stats import ECE_BINS
from .summaries import STAGES, summarize

RELIABILITY_COLUMNS = 4
"""Reliability diagrams per row of the figure (more methods wrap onto further rows)."""


def plot_all(records: Sequence[dict], out_dir: Path, stem: str, methods: Sequence[str] | None = None) -> list[Path]:
    """The SR, reliability and time plots of one protocol; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = summarize(records, methods)
    written = []
    names = [s.method for s in rows]
    y = np.arange(len(rows))

    fig, ax = plt.subplots(figsize=(7, 0.5 * len(rows) + 1.4))
    sr = np.array([s.sr for s in rows]) * 100
    lo = np.array([s.sr_low for s in rows]) * 100
    hi = np.array([s.sr_high for s in rows]) * 100
    ax.barh(y, np.nan_to_num(sr), color="tab:blue", alpha=0.75)
    ax.errorbar(np.nan_to_num(sr), y, xerr=[np.nan_to_num(sr - lo), np.nan_to_num(hi - sr)], fmt="none", ecolor="k", capsize=4)
    for yi, s in zip(y, rows):
        ax.text(101, yi, f"{s.success}/{s.trials - s.error}", va="center", fontsize=8)
    ax.set_yticks(y, names)
    ax.invert_yaxis()
    ax.set_xlim(0, 112)
    ax.set_xlabel("success rate (%), 95 % Wilson interval")
    ax.set_title(f"{stem}: success rate per method")
    fig.tight_layout()
    written.append(_save(fig, out_dir / f"{stem}_sr.png"))
    plt.close(fig)

    prob = [s for s in rows if s.ece_n > 0]
    if prob:
        ncol = min(len(prob), RELIABILITY_COLUMNS)
        nrow = -(-len(prob) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(3.3 * ncol, 3.4 * nrow), squeeze=False)
        for ax in axes.flat[len(prob):]:  # a grid's unused panels
            ax.set_axis_off()
        edges = np.linspace(0, 1, ECE_BINS + 1)
        for ax, s in zip(axes.flat, prob):
            conf = np.array([float(r["p_success"]) for r in records if r["method"] == s.method
                             and r["outcome"] != "error" and r.get("p_success") is not None])
            ok = np.array([r["outcome"] == "success" for r in records if r["method"] == s.method
                           and r["outcome"] != "error" and r.get("p_success") is not None], dtype=float)
            idx = np.minimum((conf * ECE_BINS).astype(int), ECE_BINS - 1)
            acc = np.array([ok[idx == b].mean() if (idx == b).any() else np.nan for b in range(ECE_BINS)])
            cnt = np.array([(idx == b).sum() for b in range(ECE_BINS)])
            ax.bar(edges[:-1], np.nan_to_num(acc), width=1 / ECE_BINS, align="edge", color="tab:blue", alpha=0.75,
                   edgecolor="k", linewidth=0.5, label="success rate")
            ax.plot([0, 1], [0, 1], "k--", linewidth=1, label="calibrated")
            for b in np.flatnonzero(cnt):  # grasps per bin, at the foot of its bar
                ax.text(edges[b] + 0.5 / ECE_BINS, 0.015, str(cnt[b]), ha="center", fontsize=6, color="w" if acc[b] > 0.05 else "k")
            ax.set_xlim(0, 1)
            ax.set_ylim(0, 1)
            ax.set_xlabel("predicted p_S of the executed grasp")
            ax.set_ylabel("observed success")
            ax.set_title(f"{s.method}\nECE {s.ece:.3f} (n={s.ece_n})", fontsize=9)
        axes[0][0].legend(fontsize=7, loc="upper left")
        fig.tight_layout()
        written.append(_save(fig, out_dir / f"{stem}_reliability.png"))
        plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 0.5 * len(rows) + 2.0))
    left = np.zeros(len(rows))
    for (key, label), color in zip(STAGES, ("tab:gray", "tab:orange", "tab:green", "tab:purple", "tab:red")):
        vals = np.nan_to_num(np.array([s.times[key] for s in rows]))
        ax.barh(y, vals, left=left, color=color, label=label)
        left += vals
    ax.set_yticks(y, names)
    ax.invert_yaxis()
    ax.set_xlabel("median seconds per trial, stacked by stage")
    ax.set_title(f"{stem}: time per stage")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.35 if len(rows) < 3 else -0.15), ncol=len(STAGES),
              frameon=False)
    fig.tight_layout()
    written.append(_save(fig, out_dir / f"{stem}_times.png"))
    plt.close(fig)
    return written


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
