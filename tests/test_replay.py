"""``activegrasp replay``: a video of one trial, re-run with the runner's trial worker, compared with its record."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from benchmarks import cli
from benchmarks.records import read_jsonl
from benchmarks.replay import ReplayConfig, ReplayError, read_video, replay

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "site" / "quick.jsonl"
HAVE_FFMPEG = importlib.util.find_spec("imageio_ffmpeg") is not None


def test_replay_of_a_recorded_trial(tmp_path, capsys):
    out = tmp_path / ("trial0.mp4" if HAVE_FFMPEG else "trial0.gif")
    cfg = ReplayConfig(fps=5, size=(256, 256), sim_seconds_per_frame=0.5, hold_s=1.0)
    res = replay("quick", "random+antipodal", 0, out, results=FIXTURE, config=cfg)
    rec = next(r for r in read_jsonl(FIXTURE) if r["method"] == "random+antipodal" and r["trial"] == 0)
    assert res.recorded == rec
    if res.record["host_facts"]["bits_key"] == rec["host_facts"]["bits_key"]:  # the host that made it: the same episode
        assert res.differences == [], res.differences
    frames = read_video(out)
    assert len(frames) == res.frames >= 8  # after the reset, the views' motions, the grasp, and the held last frame
    h, w = frames[0].shape[:2]
    assert (w % 16, h % 16) == (0, 0) and w >= 256 + 64 and h >= 256
    moving = [np.abs(a.astype(int) - b.astype(int)).mean() for a, b in zip(frames, frames[1:])]
    assert max(moving) > 1.0  # the arm moves: not one picture repeated
    assert moving[-1] < 0.5  # the held last frame


def test_replay_bad_input_is_named(tmp_path, capsys):
    for argv, msg in ((["--out", str(tmp_path / "a.avi")], "must end in .mp4 or .gif"),
                      (["--out", str(tmp_path / "a.gif"), "--trial", "4"], "has trials 0 to 3"),
                      (["--out", str(tmp_path / "a.gif"), "--method", "random+antipdal"], "unknown grasp policy"),
                      (["--out", str(tmp_path / "a.gif"), "--protocol", "quik"], "unknown protocol 'quik'")):
        base = {"--protocol": "quick", "--method": "random+antipodal", "--trial": "0"}
        args = []
        for k, v in base.items():
            if k not in argv:
                args += [k, v]
        assert cli.main(["replay", *args, *argv]) == 2
        assert msg in capsys.readouterr().err
    with pytest.raises(ReplayError, match="fps must be an integer"):
        ReplayConfig(fps=0)
    assert cli.main(["replay", "--protocol", "quick", "--method", "random+antipodal", "--trial", "0", "--out",
                     str(tmp_path / "a.gif"), "--size", "160x120"]) == 2
    assert "each in [256, 1920]" in capsys.readouterr().err
    assert not (tmp_path / "a.gif").exists()


def test_the_third_person_view_sketches_the_grasp_where_it_projects():
    """The grasp drawn into the third-person render: yellow pixels appear around the projection of the grasp
    centre, and nothing changes far from it."""
    from activegrasp_env.config import WorldConfig
    from activegrasp_env.thirdperson import _AT, _EYE, render_third_person
    from activegrasp_env.world import World

    world = World(WorldConfig())
    try:
        row = np.array([0.45, 0.05, 0.12, 1.0, 0.0, 0.0, 0.0, 0.08])  # pointing down, fingers along world y
        plain, drawn = render_third_person(world, size=(320, 256)), render_third_person(world, size=(320, 256), grasp=row)
    finally:
        world.close()
    diff = np.abs(plain.astype(int) - drawn.astype(int)).sum(axis=2) > 0
    ys, xs = np.nonzero(diff)
    assert 30 < len(ys) < 0.05 * diff.size
    yellow = (drawn[..., 0] > 200) & (drawn[..., 1] > 150) & (drawn[..., 2] < 80) & diff
    assert yellow.sum() > 10
    # the drawing lies around where the grasp centre projects (a 320 x 256 view, fov 45 deg, from _EYE to _AT)
    from activegrasp_env.geometry import look_at
    from activegrasp_env.thirdperson import _project

    f = 128 / np.tan(np.deg2rad(22.5))
    K = np.array([[f, 0, 160], [0, f, 128], [0, 0, 1.0]])
    (u, v), = _project(K, np.linalg.inv(look_at(_EYE, _AT)), row[None, :3])
    assert abs(np.median(xs) - u) < 25 and abs(np.median(ys) - v) < 25
