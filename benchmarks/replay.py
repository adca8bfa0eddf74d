"""``activegrasp replay``: a short video of one trial of a protocol, through its views and its grasp.

    activegrasp replay --protocol paper100 --method activegrasp+ebm-centred --trial 37 --out trial37.mp4
    activegrasp replay --protocol quick --method random+antipodal --trial 0 --out trial0.gif --results results/

The trial is run again with the runner's own :class:`~benchmarks.trial_worker.TrialWorker` (same protocol,
method and seed: on the host that made the records it is the recorded episode; elsewhere it may differ, and the
command says so). Each frame is the third-person render of the scene (the wrist camera's frustum in red, the
candidate views as blue dots; :func:`activegrasp_env.thirdperson.render_third_person`) beside what the wrist camera
sees at that moment, colour above depth, the target outlined as in the demo's view sheet; the last frames show
the last view with the executed grasp drawn in and the outcome. Frames are taken every
``ReplayConfig.sim_seconds_per_frame`` of simulated time after the reset (the views' arm motions and the grasp).

``.gif`` is written with Pillow; ``.mp4`` (H.264) by the ffmpeg binary of imageio-ffmpeg (``pip install
'activegrasp[video]'``). With the trial's record (``--results``, default ``results/<protocol>``), the re-run's
outcome, views and p_S are compared with it.
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

FORMATS = (".mp4", ".gif")


class ReplayError(ValueError):
    """A replay that cannot be made: the message says what was wrong and what is allowed."""


@dataclass(frozen=True)
class ReplayConfig:
    """How the video is made."""

    fps: int = 10
    """Frames per second of the video."""
    sim_seconds_per_frame: float = 0.2
    """Simulated seconds between frames (0.2 at 10 fps: twice real time)."""
    size: tuple[int, int] = (480, 360)
    """Width and height of the third-person render, pixels."""
    view_scale: float = 0.5
    """Scale of the wrist view beside it (0.5: a 256 px view is shown at 128 px)."""
    hold_s: float = 2.0
    """Seconds the last frame (last view, executed grasp, outcome) is held."""

    def __post_init__(self) -> None:
        if not (isinstance(self.fps, int) and 1 <= self.fps <= 60):
            raise ReplayError(f"fps must be an integer in [1, 60], got {self.fps!r}")
        if not self.sim_seconds_per_frame > 0:
            raise ReplayError(f"sim_seconds_per_frame must be > 0, got {self.sim_seconds_per_frame!r}")
        if len(self.size) != 2 or min(self.size) < 256 or max(self.size) > 1920:
            raise ReplayError(f"size must be (width, height) in pixels, each in [256, 1920] (the simulator's camera "
                              f"renders at least 256 x 256), got {self.size!r}")


@dataclass
class ReplayResult:
    path: Path
    frames: int
    record: dict
    """The re-run's record."""
    recorded: dict | None
    """The results file's record of the trial (None when there is none)."""
    differences: list[str] = field(default_factory=list)
    """What differs between the two (:func:`benchmarks.trial_drawing.compare`)."""


def find_record(results: str | Path, protocol: str, method: str, trial: int) -> dict | None:
    """The record of (method, trial) among ``results``' records of ``protocol``, or None."""
    from .site.data import load_groups

    groups, _ = load_groups([results])
    for g in groups:
        if g.protocol == protocol:
            for r in g.records:
                if r["method"] == method and int(r["trial"]) == trial:
                    return r
    return None


class _Recorder:
    """Takes the frames: installed on the env's world at the reset, it renders every few physics steps."""

    def __init__(self, config: ReplayConfig, caption: str, episode):
        self.config, self.caption, self.ep = config, caption, episode
        self.frames: list[np.ndarray] = []
        self.world = self.candidates = None
        self.budget = 0
        self._steps = 0

    def on_reset(self, env, obs: dict, info: dict) -> None:
        self.world = env.unwrapped.world
        self.candidates = np.asarray(obs["candidate_poses"])
        self.budget = int(obs["views_left"])
        dt = float(self.world.config.time_step)
        every = max(1, round(self.config.sim_seconds_per_frame / dt))
        step = self.world.step  # the bound method every motion calls, one physics step at a time

        def stepping(n: int = 1) -> None:
            for _ in range(n):
                step(1)
                self._steps += 1
                if self._steps % every == 0:
                    self.grab()

        self.world.step = stepping  # an instance attribute: this world only, for this episode
        self.grab("after the reset")

    def release(self) -> None:
        if self.world is not None and "step" in vars(self.world):
            del self.world.step

    def phase(self) -> str:
        stage = self.ep.stage
        if stage in ("select", "view_step"):
            return f"view {len(self.ep.chosen_views) + 1} of {self.budget}"
        return {"grasp_decision": "choosing the grasp", "grasp_execution": "executing the grasp"}.get(stage, stage)

    def grab(self, phase: str | None = None, view=None, grasp=None, K=None, lines: tuple[str, ...] = ()) -> np.ndarray:
        from activegrasp_env.thirdperson import render_third_person

        from .trial_drawing import ThumbnailStyle, draw_grasp
        from .view_sheet import SheetStyle, _font, _tiles

        c = self.config
        scene = render_third_person(self.world, self.candidates, size=c.size, grasp=grasp)
        if view is None:
            view = self.world.render(self.world.camera_pose())
        rgb, depth = _tiles(view, SheetStyle(scale=c.view_scale))
        if grasp is not None:
            rgb = draw_grasp(rgb, grasp, view.pose, K, c.view_scale, ThumbnailStyle())
            depth = draw_grasp(depth, grasp, view.pose, K, c.view_scale, ThumbnailStyle())
        th, tw = rgb.shape[:2]
        bar = 22 * (1 + len(lines))
        w, h = c.size[0] + 8 + tw, bar + max(c.size[1], 2 * th + 4)
        w, h = -(-w // 16) * 16, -(-h // 16) * 16  # H.264 wants multiples of 16
        canvas = Image.new("RGB", (w, h), (255, 255, 255))
        canvas.paste(Image.fromarray(scene), (0, bar))
        canvas.paste(Image.fromarray(rgb), (c.size[0] + 8, bar))
        canvas.paste(Image.fromarray(depth), (c.size[0] + 8, bar + th + 4))
        draw = ImageDraw.Draw(canvas)
        font = _font(14)
        draw.text((6, 4), f"{self.caption}: {phase or self.phase()}", fill=(0, 0, 0), font=font)
        for i, line in enumerate(lines, 1):
            draw.text((6, 4 + 22 * i), line, fill=(0, 0, 0), font=font)
        frame = np.asarray(canvas)
        self.frames.append(frame)
        return frame


def replay(protocol: str, method: str, trial: int, out: str | Path, results: str | Path | None = None,
           config: ReplayConfig | None = None) -> ReplayResult:
    """Run trial ``trial`` of ``method`` on ``protocol`` again and write its video to ``out`` (.mp4 or .gif)."""
    from activegrasp_env.observation import views_from_observation
    from policies.episode import Episode

    from .methods import MethodError, parse_method
    from .protocol import ProtocolError, load_protocol, protocol_hash, trial_list
    from .site.data import SiteError
    from .trial_drawing import compare
    from .trial_worker import TrialWorker

    config = config or ReplayConfig()
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise ReplayError(f"--out {out}: the video's name must end in {' or '.join(FORMATS)}")
    if out.suffix.lower() == ".mp4":
        _check_ffmpeg()
    try:
        proto = load_protocol(protocol)
        meth = parse_method(method)
    except (ProtocolError, MethodError) as e:
        raise ReplayError(str(e)) from None
    trials = trial_list(proto)
    if not 0 <= trial < len(trials):
        raise ReplayError(f"--trial {trial}: protocol {proto.name!r} has trials 0 to {len(trials) - 1}")
    digest = protocol_hash(proto, trials)
    recorded = None
    if results is not None:
        try:
            recorded = find_record(results, proto.name, meth.name, trial)
        except SiteError as e:
            raise ReplayError(str(e)) from None
        if recorded is None:
            print(f"activegrasp replay: {results} has no record of {meth.name} on trial {trial} of {proto.name}: "
                  "nothing to compare the replay with", file=sys.stderr)
        elif recorded.get("protocol_hash") != digest:
            print(f"activegrasp replay: warning: the record was made with protocol hash {recorded.get('protocol_hash')}, "
                  f"the protocol file now has {digest}: its trials changed since the run", file=sys.stderr)
    ep = Episode()
    rec_frames = _Recorder(config, f"{meth.name}, trial {trial} of {proto.name}", ep)
    worker = TrialWorker(proto, digest, len(trials), threads=1)
    try:
        rerun = worker.run(meth, trials[trial], episode=ep, on_reset=rec_frames.on_reset)
        if rerun["outcome"] == "error" or rec_frames.world is None:
            raise ReplayError(f"the trial did not run through: {rerun.get('reason')} (stage {rerun.get('error_stage')})")
        obs = ep.observation
        views = views_from_observation(obs)
        k = int(rerun.get("executed_index", -1))
        grasp = ep.grasps[k] if ep.grasps is not None and 0 <= k < len(ep.grasps) else None
        p = rerun.get("p_success")
        lines = (f"outcome {rerun['outcome']}" + (f", p_S {p:.2f}" if p is not None else "") + f": {rerun['reason']}"[:110],)
        last = rec_frames.grab("the last view and the executed grasp" if grasp is not None else "no grasp executed",
                               view=views[-1], grasp=grasp, K=np.asarray(obs["intrinsics"], dtype=np.float64), lines=lines)
        rec_frames.frames += [last] * max(0, round(config.hold_s * config.fps) - 1)
    finally:
        rec_frames.release()
        worker.close()
    _write(rec_frames.frames, out, config.fps)
    return ReplayResult(out, len(rec_frames.frames), rerun, recorded, compare(recorded, rerun) if recorded else [])


def ffmpeg_exe() -> str:
    """The ffmpeg binary that imageio-ffmpeg ships (or the one it finds); ReplayError saying how to get it."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ReplayError("an .mp4 needs imageio-ffmpeg: pip install 'activegrasp[video]' (or write a .gif, which "
                          "needs only Pillow)") from None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as e:
        raise ReplayError(f"imageio-ffmpeg finds no ffmpeg binary ({e}); reinstall it, or write a .gif") from None


def _check_ffmpeg() -> None:
    ffmpeg_exe()


def _write(frames: list[np.ndarray], out: Path, fps: int) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    frames = [f if f.shape[:2] == (h, w) else np.asarray(Image.fromarray(f).resize((w, h))) for f in frames]
    if out.suffix.lower() == ".gif":
        imgs = [Image.fromarray(f).quantize(colors=256, method=Image.Quantize.MEDIANCUT) for f in frames]
        imgs[0].save(out, save_all=True, append_images=imgs[1:], duration=round(1000 / fps), loop=0, optimize=True)
        return
    # ffmpeg reads the raw RGB frames on stdin (imageio-ffmpeg's binary; run directly, so its pipes are closed here)
    cmd = [ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", str(fps), "-i", "-", "-an", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "23",
           "-movflags", "+faststart", str(out)]
    done = subprocess.run(cmd, input=b"".join(np.ascontiguousarray(f, dtype=np.uint8).tobytes() for f in frames),
                          capture_output=True)
    if done.returncode:
        raise ReplayError(f"ffmpeg could not write {out}: {done.stderr.decode(errors='replace')[-500:]}")


def read_video(path: str | Path) -> list[np.ndarray]:
    """The frames of a video this module wrote (.gif with Pillow, .mp4 decoded by ffmpeg), as (H, W, 3) uint8."""
    path = Path(path)
    if path.suffix.lower() == ".gif":
        with Image.open(path) as im:
            out = []
            for i in range(im.n_frames):
                im.seek(i)
                out.append(np.asarray(im.convert("RGB")))
            return out
    probe = subprocess.run([ffmpeg_exe(), "-i", str(path)], capture_output=True, text=True)
    m = re.search(r"Video:.*?, (\d+)x(\d+)", probe.stderr)
    if not m:
        raise ReplayError(f"{path}: ffmpeg finds no video stream")
    w, h = int(m[1]), int(m[2])
    raw = subprocess.run([ffmpeg_exe(), "-loglevel", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
                         capture_output=True, check=True).stdout
    return list(np.frombuffer(raw, dtype=np.uint8).reshape(-1, h, w, 3))


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT, e.g. 480x360") from None
    return w, h


def main(argv: list[str] | None = None) -> int:
    """``activegrasp replay``."""
    ap = argparse.ArgumentParser(prog="activegrasp replay", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--protocol", required=True, help="a shipped protocol (quick, paper100, ...) or a .toml path")
    ap.add_argument("--method", required=True, help="the method, as in the records (e.g. activegrasp+ebm-centred)")
    ap.add_argument("--trial", required=True, type=int, help="the trial index (the 'trial' of a record, from 0)")
    ap.add_argument("--out", required=True, help="the video file: .mp4 (needs activegrasp[video]) or .gif")
    ap.add_argument("--results", default=None,
                    help="results folder or .jsonl with the trial's record, to compare the replay with (default: "
                         "results/<protocol> when it exists)")
    ap.add_argument("--fps", type=int, default=ReplayConfig.fps)
    ap.add_argument("--size", type=_size, default=ReplayConfig.size, help="third-person render size (default 480x360)")
    ap.add_argument("--sim-seconds-per-frame", type=float, default=ReplayConfig.sim_seconds_per_frame)
    a = ap.parse_args(argv)
    results = a.results
    if results is None and Path("results", a.protocol).is_dir():
        results = Path("results", a.protocol)
    try:
        config = ReplayConfig(fps=a.fps, size=a.size, sim_seconds_per_frame=a.sim_seconds_per_frame)
        res = replay(a.protocol, a.method, a.trial, a.out, results, config)
    except (ReplayError, FileNotFoundError) as e:
        print(f"activegrasp replay: {e}", file=sys.stderr)
        return 2
    r = res.record
    print(f"wrote {res.path} ({res.frames} frames at {a.fps} fps): {r['outcome']} ({r['reason']})")
    if res.recorded is not None:
        if res.differences:
            print("the replay differs from the record (another host, or code or models changed since the run): "
                  + "; ".join(res.differences))
        else:
            print("the replay is the recorded episode (same views, outcome and p_S)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
