"""Learning curve of a grasp-model training run (``python -m experiments.training_curve RUN --out PNG``).

Plots, against the training step, the total loss, the two DSM terms and the batch AP of p_S / p_F from the
run's ``log.csv``, and the temperature; a resumed run's rows join up (its ``seconds`` restart).
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="training run directory (with log.csv)")
    ap.add_argument("--out", default=None, help="PNG path (default: RUN/learning_curve.png)")
    a = ap.parse_args(argv)
    run = Path(a.run)
    with open(run / "log.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{run}/log.csv has no rows yet")
    col = lambda k: [float(r[k]) for r in rows]  # noqa: E731
    step = col("step")
    fig, ax = plt.subplots(1, 3, figsize=(10, 2.8), dpi=90)
    ax[0].plot(step, col("total"), label="total")
    ax[0].plot(step, col("dsm_pos"), label="DSM successes", alpha=0.7)
    ax[0].plot(step, col("dsm_neg"), label="DSM failures", alpha=0.7)
    ax[0].set_title("losses")
    ax[1].plot(step, col("ap_s"), label="AP of p_S")
    ax[1].plot(step, col("ap_f"), label="AP of p_F")
    ax[1].set_ylim(0, 1)
    ax[1].set_title("batch AP (k < 0.01)")
    ax[2].plot(step, col("temperature"))
    ax[2].set_title("temperature T")
    for x in ax:
        x.set_xlabel("step")
        x.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    out = Path(a.out) if a.out else run / "learning_curve.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    print(f"wrote {out} ({len(rows)} rows, steps {int(step[0])}-{int(step[-1])})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
