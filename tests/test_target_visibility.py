"""benchmarks.target_visibility: how much of each object the initial view sees, from the paper's eye or another."""
import json
import math
from pathlib import Path

import pytest

from benchmarks.target_visibility import main, measure

ROOT = Path(__file__).resolve().parents[1]


def test_visibility_from_the_first_view_and_from_another_eye(tmp_path):
    """Fractions in [0, 1] per object; the committed figures of the procedural pool are what the first view gives
    here (same renderer bits on this host); another eye sees the pile otherwise, and is only written elsewhere."""
    pool = ROOT / "assets/scenes/pool/procedural"
    first = measure(pool, count=1, progress=False)
    (name, fig), = first["scenes"].items()
    assert all(f is None or 0.0 <= f <= 1.0 for f in fig["fraction"])
    committed = json.loads((pool / "visibility.json").read_text())["scenes"][name]["fraction"]
    assert all((a is None) == (b is None) and (a is None or math.isclose(a, b, abs_tol=0.02))
               for a, b in zip(fig["fraction"], committed))
    side = measure(pool, count=1, progress=False, eye=(0.25, -0.4, 0.15))
    assert side["view"]["eye"] == [0.25, -0.4, 0.15] and side["scenes"][name]["visible"] != fig["visible"]
    with pytest.raises(SystemExit):  # another eye must not overwrite the committed figures of the first view
        main(["--scenes", str(pool), "--count", "1", "--eye", "0.25", "-0.4", "0.15"])
