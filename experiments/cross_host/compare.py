"""Compare the cross-host reruns outcome by outcome, and the stage fingerprints stage by stage.

    .venv/bin/python -m experiments.cross_host.compare          # Markdown tables on stdout

Record pairs: the committed paper100 records (their host was not recorded) against each setting's rerun, and the
settings against each other. A "same record" is every deterministic field equal (wall times and host facts aside).
"""
from __future__ import annotations

import itertools
import json
import sys
from pathlib import Path

from benchmarks.records import latest_records, read_jsonl

ROOT = Path(__file__).resolve().parents[2]
SETTINGS = ("native", "avx2", "generic", "nofma")
METHODS = ("random+antipodal", "random+ebm-centred")
IGNORE = {"timings", "wall_s", "host_facts", "trial_hash", "reused_from"}
STAGES = ("scene_poses", "physics_2s", "arm_q", "images", "reachable", "input_points", "ebm_grasps", "fisher_scores")


def _records(path: Path) -> dict[tuple[str, int], dict]:
    return latest_records(read_jsonl(path)) if path.is_file() else {}


def _same(a: dict, b: dict) -> bool:
    return {k: v for k, v in a.items() if k not in IGNORE} == {k: v for k, v in b.items() if k not in IGNORE}


def record_table(sources: dict[str, dict]) -> list[str]:
    lines = ["| A | B | method | paired trials | same reachable count | same views | same outcome | same p_S | "
             "same record | outcome A -> B where they differ |", "|---|---|---|---|---|---|---|---|---|---|"]
    names = list(sources)
    for a, b in itertools.combinations(names, 2):
        for m in METHODS:
            keys = sorted(k for k in sources[a] if k[0] == m and k in sources[b])
            if not keys:
                continue
            pa = [(sources[a][k], sources[b][k]) for k in keys]
            n = len(pa)
            diff = [f"{k[1]}: {x['outcome']}->{y['outcome']}" for k, (x, y) in zip(keys, pa) if x["outcome"] != y["outcome"]]
            lines.append(
                f"| {a} | {b} | {m} | {n} | {sum(x['num_reachable_candidates'] == y['num_reachable_candidates'] for x, y in pa)} | "
                f"{sum(x['views'] == y['views'] for x, y in pa)} | {sum(x['outcome'] == y['outcome'] for x, y in pa)} | "
                f"{sum(x['p_success'] == y['p_success'] for x, y in pa) if m.endswith('centred') else '-'} | "
                f"{sum(_same(x, y) for x, y in pa)} | {', '.join(diff) or '-'} |")
    return lines


def probe_table(probes: dict[str, dict[int, dict]]) -> list[str]:
    base = "native"
    lines = [f"| stage | " + " | ".join(f"{s} = {base}" for s in probes if s != base) + " |",
             "|---|" + "---|" * (len(probes) - 1)]
    for stage in STAGES:
        cells = []
        for s, rows in probes.items():
            if s == base:
                continue
            keys = sorted(set(rows) & set(probes[base]))
            cells.append(f"{sum(rows[k][stage] == probes[base][k][stage] for k in keys)} / {len(keys)}")
        lines.append(f"| {stage} | " + " | ".join(cells) + " |")
    return lines


def main() -> int:
    sources = {"committed": _records(ROOT / "results/paper100/paper100.jsonl")}
    for s in SETTINGS:
        sources[s] = _records(ROOT / f"experiments/cross_host/records/{s}/paper100.jsonl")
    sources = {k: v for k, v in sources.items() if v}
    print("Benchmark records, trial by trial:\n")
    print("\n".join(record_table(sources)))
    print("\nSuccesses on the paired trials (first 20 of paper100):\n")
    print("| method | " + " | ".join(sources) + " |\n|---|" + "---|" * len(sources))
    for m in METHODS:
        cells = []
        for recs in sources.values():
            rs = [r for (mm, t), r in recs.items() if mm == m and t < 20]
            cells.append(f"{sum(r['outcome'] == 'success' for r in rs)} / {len(rs)}")
        print(f"| {m} | " + " | ".join(cells) + " |")
    probes = {}
    for s in SETTINGS:
        f = ROOT / f"experiments/cross_host/records/{s}/probe.jsonl"
        if f.is_file():
            probes[s] = {r["trial"]: r for r in read_jsonl(f)}
    if "native" in probes and len(probes) > 1:
        print("\nStage fingerprints equal to the native setting's (trials):\n")
        print("\n".join(probe_table(probes)))
    for s, recs in sources.items():
        hosts = {json.dumps(r.get("host_facts", {}).get("bits_key")) for r in recs.values()}
        print(f"\n{s}: {len(recs)} records, host keys {sorted(hosts)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
