"""Summarise experiments/drop_basin/results/basin.jsonl: for the grasps the benchmark executed, what the free hand
gets at the grasp itself and at each small perturbation of it, split by the benchmark's outcome.

    python -m experiments.drop_basin.report            # prints the tables (Markdown)
"""
from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

from .__main__ import OUT, perturbations

OUTCOMES = ("success", "drop", "fail", "invalid")


def load(path: Path = OUT) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def tables(rows: list[dict]) -> str:
    names = [n for n, _ in perturbations()]
    lines = []
    for arm in ("success", "drop"):
        rs = [r for r in rows if r["outcome"] == arm and "replays" in r]
        if not rs:
            continue
        lines += [f"**Benchmark outcome {arm}** ({len(rs)} trials): free-hand outcome of the same grasp and of each "
                  "perturbation, counts", "", "| perturbation | " + " | ".join(OUTCOMES) + " |",
                  "|---|" + "---|" * len(OUTCOMES)]
        for n in names:
            c = Counter(r["replays"][n] for r in rs)
            lines.append(f"| {n} | " + " | ".join(str(c.get(o, 0)) for o in OUTCOMES) + " |")
        moved = [r for r in rs if r["replays"]["none"] == arm]
        held = Counter()
        for r in moved:
            others = [r["replays"][n] for n in names[1:]]
            held["any success"] += "success" in others
            held["any drop"] += "drop" in others
            held["majority same"] += sum(o == arm for o in others) > len(others) / 2
        executed = [r["replays"][n] for r in moved for n in names[1:] if r["replays"][n] != "invalid"]
        share = Counter(executed)
        lines += ["", f"Of the {len(moved)} whose free-hand replay ends as the benchmark did ({arm}): a perturbation "
                  f"succeeds in {held['any success']}, drops in {held['any drop']}; most of the "
                  f"{len(names) - 1} perturbations end as the grasp did in {held['majority same']}. Of their "
                  f"{len(executed)} perturbed grasps the hand executed (not refused as invalid), "
                  f"{share['success']} succeed ({share['success'] / max(1, len(executed)):.0%}) and {share['drop']} drop "
                  f"({share['drop'] / max(1, len(executed)):.0%}).", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    path = Path(argv[0]) if argv else OUT
    print(tables(load(path)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
