"""benchmarks.view_stats: candidate elevations match the protocol's lattice; the tables from a small JSONL."""
from __future__ import annotations

import json

import numpy as np

from activegrasp_env.protocol import ProtocolConfig, candidate_view_poses
from benchmarks.view_stats import candidate_elevation_deg, main, view_statistics


def test_elevations_match_the_candidate_poses():
    cfg = ProtocolConfig()
    centre = np.array([0.1, -0.2, 0.05])
    poses = candidate_view_poses(centre, cfg, np.random.default_rng(0))
    d = poses[:, :3, 3] - centre
    measured = np.degrees(np.arcsin(d[:, 2] / np.linalg.norm(d, axis=1)))
    got = candidate_elevation_deg(np.arange(cfg.num_candidates), cfg.num_candidates, cfg.min_elevation_deg)
    np.testing.assert_allclose(got, measured, atol=1e-9)
    assert got[0] > 85 and abs(got[-1] - cfg.min_elevation_deg) < 1.0  # index 0 at the top, the last near the cap's edge


def test_tables_by_hand(tmp_path, capsys):
    recs = [
        {"method": "a", "trial": 0, "views": [0, 1], "camera_path_length": 1.0, "outcome": "success"},
        {"method": "a", "trial": 1, "views": [2, 3], "camera_path_length": 2.0, "outcome": "drop"},
        {"method": "b", "trial": 0, "views": [0, 5], "camera_path_length": 3.0, "outcome": "fail"},
        {"method": "b", "trial": 1, "views": [9, 8], "camera_path_length": 1.0, "outcome": "error"},  # left out
    ]
    md = view_statistics(recs)
    (row_a,) = [x for x in md.splitlines() if x.startswith("| a | 4 |")]
    assert row_a.endswith("| 100% | 1.50 |")  # all of a's views are near the top; mean path of its two trials
    assert "| a | b | 1 | 100% | 1.00 |" in md  # only trial 0 is paired; its first view and one view shared
    f = tmp_path / "p.jsonl"
    f.write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert main([str(tmp_path)]) == 0 and capsys.readouterr().out == md
