"""Field-by-field equality of two benchmark runs of the same trials (issue 29: behaviour kept by the refactor).

    .venv/bin/python -m experiments.refactor_parity.compare BEFORE.jsonl AFTER.jsonl

Both runs must come from one host (records are host-dependent). Wall times (``timings``, ``wall_s``) are left
out; so is ``method`` when ``--same-method A=B`` maps a renamed method onto its old name. Prints one line per
(method, trial) that differs, with the differing fields, and a summary; exits 1 if anything differs.
"""
from __future__ import annotations

import argparse
import sys

from benchmarks.records import WALL_KEYS, latest_records, read_jsonl


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--same-method", nargs="*", default=[], metavar="NEW=OLD",
                    help="methods renamed between the runs (compared under the old name)")
    a = ap.parse_args(argv)
    rename = dict(x.split("=", 1) for x in a.same_method)
    before = latest_records(read_jsonl(a.before))
    after = {(rename.get(m, m), t): r for (m, t), r in latest_records(read_jsonl(a.after)).items()}
    keys = sorted(set(before) | set(after))
    differing = 0
    for key in keys:
        if key not in before or key not in after:
            print(f"{key}: only in {'after' if key in after else 'before'}")
            differing += 1
            continue
        b, c = before[key], after[key]
        fields = sorted(k for k in set(b) | set(c) if k not in WALL_KEYS and not (k == "method" and key[0] in rename.values())
                        and b.get(k) != c.get(k))
        if fields:
            differing += 1
            print(f"{key}: {', '.join(f'{k}: {b.get(k)!r} -> {c.get(k)!r}' for k in fields)}"[:400])
    print(f"{len(keys) - differing} of {len(keys)} (method, trial) records equal field by field (wall times aside)")
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main())
