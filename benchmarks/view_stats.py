"""Which views each method chose, from benchmark records (``python -m benchmarks.view_stats results/paper400``).

Per method: the elevation of its chosen candidate views (quartiles and the share above 60 degrees), the mean
camera path, and, per pair of methods on the same trials, how many of their views they share. Candidate
``i`` of a protocol lies at a fixed elevation (the Fibonacci lattice of :func:`activegrasp_env.protocol.
candidate_view_poses` covers the cap from the lowest index at the top down to ``min_elevation_deg``), so the
records' view indices are enough.
"""
from __future__ import annotations

import argparse
import itertools

import numpy as np

from .records import RecordsError, read_results


def candidate_elevation_deg(index, num_candidates: int = 128, min_elevation_deg: float = 10.0) -> np.ndarray:
    """Elevation (degrees above the target's horizontal plane) of candidate view ``index`` (array-like)."""
    i = np.asarray(index, dtype=np.float64)
    unit_z = 1.0 - 2.0 * (i + 0.5) / num_candidates
    z0 = np.sin(np.radians(min_elevation_deg))
    return np.degrees(np.arcsin(z0 + (1.0 - z0) * (unit_z + 1.0) / 2.0))


def view_statistics(records: list[dict], num_candidates: int = 128, min_elevation_deg: float = 10.0) -> str:
    """Markdown tables of the chosen views' elevations per method and of the views shared by method pairs."""
    by_method: dict[str, dict[int, dict]] = {}
    for r in records:
        if r.get("outcome") != "error":
            by_method.setdefault(r["method"], {})[int(r["trial"])] = r
    lines = ["| Method | views | elevation quartiles (deg) | above 60 deg | camera path (m, mean) |", "|---|---|---|---|---|"]
    for m, trials in by_method.items():
        idx = [i for r in trials.values() for i in r.get("views", [])]
        if not idx:
            continue
        e = candidate_elevation_deg(idx, num_candidates, min_elevation_deg)
        q = np.percentile(e, [25, 50, 75])
        path = np.mean([r.get("camera_path_length", 0.0) for r in trials.values()])
        lines.append(f"| {m} | {len(idx)} | {q[0]:.0f} / {q[1]:.0f} / {q[2]:.0f} | {np.mean(e > 60):.0%} | {path:.2f} |")
    lines += ["", "| A | B | paired trials | same first view | views shared (mean per trial) |", "|---|---|---|---|---|"]
    for a, b in itertools.combinations(by_method, 2):
        common = sorted(set(by_method[a]) & set(by_method[b]))
        pairs = [(by_method[a][t].get("views", []), by_method[b][t].get("views", [])) for t in common]
        pairs = [(va, vb) for va, vb in pairs if va and vb]
        if pairs:
            first = np.mean([va[0] == vb[0] for va, vb in pairs])
            shared = np.mean([len(set(va) & set(vb)) for va, vb in pairs])
            lines.append(f"| {a} | {b} | {len(pairs)} | {first:.0%} | {shared:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    from activegrasp_env.protocol import ProtocolConfig

    d = ProtocolConfig()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="a results JSONL file or a folder of them (activegrasp bench run --out)")
    ap.add_argument("--num-candidates", type=int, default=d.num_candidates)
    ap.add_argument("--min-elevation-deg", type=float, default=d.min_elevation_deg)
    a = ap.parse_args(argv)
    try:
        records = read_results(a.results)
    except RecordsError as e:
        raise SystemExit(str(e)) from None
    print(view_statistics(records, a.num_candidates, a.min_elevation_deg), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
