"""The benchmark runner, protocols, methods and report (issue 13).

Simulator runs use the cheap method (``random+antipodal``) on procedural scenes: the quick protocol end to end,
kill -9 and resume, a trial that raises, 1 vs 2 workers, and Ray on a local instance (slow). The report's
numbers are checked against values worked out by hand from a small hand-written JSONL.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from benchmarks import report as rp
from benchmarks.methods import MethodError, parse_method, parse_methods
from benchmarks.protocol import (ProtocolError, choose_targets, load_protocol, parse_protocol, protocol_hash, trial_hashes,
                                 trial_list, trial_seed)
from benchmarks.host import bits_key, record_bits_key
from benchmarks.records import WALL_KEYS, ResultsFile, ResultsLocked, jsonable
from benchmarks.host import host_facts_for
from benchmarks.runner import RunError, run
from policies.grasping.base import GraspPolicy
from policies.views.random import RandomViewSelector

ROOT = Path(__file__).resolve().parents[1]
OUTCOMES = {"success", "drop", "fail", "invalid"}


# ------------------------------------------------------------------------------------------ user classes (import paths)
class FlakySelector(RandomViewSelector):
    """Random views, except that it raises on the trial whose seed is $ACTIVEGRASP_TEST_RAISE_SEED."""

    def reset(self, seed=None):
        super().reset(seed)
        self._raise = seed is not None and str(seed) == os.environ.get("ACTIVEGRASP_TEST_RAISE_SEED")

    def select(self, observation):
        if self._raise:
            raise RuntimeError("deliberate failure of FlakySelector")
        return super().select(observation)


class InterruptingSelector(RandomViewSelector):
    """Random views, except a Ctrl-C (KeyboardInterrupt) on the trial whose seed is $ACTIVEGRASP_TEST_RAISE_SEED."""

    def select(self, observation):
        if str(self._seed) == os.environ.get("ACTIVEGRASP_TEST_RAISE_SEED"):
            raise KeyboardInterrupt
        return super().select(observation)

    def reset(self, seed=None):
        super().reset(seed)
        self._seed = seed


class NotASelector:
    pass


class ConstantGraspPolicy(GraspPolicy):
    """A user grasp policy: no grasp at all (the env calls that Invalid)."""

    def __call__(self, views, max_grasps=16, seed=None):
        return np.full((max_grasps, 8), np.nan)


def _protocol_file(tmp_path: Path, name: str, ids: list[int], **env) -> Path:
    env_lines = "".join(f"{k} = {json.dumps(v)}\n" for k, v in env.items())
    text = (f'[protocol]\nname = "{name}"\nseed = 0\n\n[scenes]\nobject_set = "procedural"\n'
            f'dir = "assets/scenes/procedural"\nids = {ids}\n\n[targets]\nper_scene = 1\n\n[trials]\nper_target = 1\n\n'
            f"[env]\n{env_lines}")
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def _strip(records):
    """Records keyed by (method, trial), wall-clock fields removed."""
    return {(r["method"], r["trial"]): {k: v for k, v in r.items() if k not in WALL_KEYS} for r in records}


# --------------------------------------------------------------------------------------------------------- protocols
def test_least_visible_targets_rule():
    """rule = "least-visible": graspable-size objects under the visibility cut, least visible first, from the
    committed figures; the older protocols keep their hashes (the rule's fields are not in their settings)."""
    from benchmarks.protocol import least_visible_targets
    from activegrasp_env.scene import Scene

    scene = Scene.load(ROOT / "assets/scenes/procedural/0000.json")
    n = len(scene.objects)
    small = lambda name: (0.05, 0.05, 0.05)  # noqa: E731
    fr = [0.9, 0.3, float("nan"), 0.0, 0.84, 0.3] + [1.0] * (n - 6)
    assert least_visible_targets(scene, fr, 10, 0.85, 0.075, small) == [3, 1, 5, 4]
    assert least_visible_targets(scene, fr, 2, 0.85, 0.075, small) == [3, 1]
    assert least_visible_targets(scene, fr, 10, 0.85, 0.075, lambda name: (0.2, 0.2, 0.2)) == []  # none graspable
    with pytest.raises(ProtocolError, match="remeasure"):
        least_visible_targets(scene, fr[:3], 10, 0.85, 0.075, small)
    assert "target_rule" not in load_protocol("paper100").to_dict()
    with pytest.raises(ProtocolError, match="targets.rule must be one of"):
        parse_protocol({"protocol": {"name": "x"}, "targets": {"rule": "hidden"}})
    with pytest.raises(ProtocolError, match="belongs to rule"):
        parse_protocol({"protocol": {"name": "x"}, "targets": {"max_visible_fraction": 0.5}})


def test_occluded_protocol_targets(ycb_dir, tmp_path):
    """The occluded protocol's trials (their graspable sizes come from the YCB meshes) are its 51 least-visible
    targets x 4; a scene folder without the visibility figures is an error that says how to make them."""
    from benchmarks.target_visibility import load_visibility

    proto = load_protocol("occluded")
    trials = trial_list(proto)
    vis = load_visibility(ROOT / "assets/scenes/ycb")
    assert len(trials) == 4 * len({(t.scene, t.target) for t in trials}) == 204
    assert all(vis[t.scene][t.target] < 0.85 for t in trials)
    assert protocol_hash(load_protocol("paper100"), trial_list(load_protocol("paper100"))) == "f38b0e527ee85e88"
    # a scene folder without the figures: the error says how to make them
    text = (ROOT / "benchmarks/protocols/occluded.toml").read_text().replace('dir = "assets/scenes/ycb"', f'dir = "{tmp_path}"')
    import shutil
    for f in ("index.json", "0000.json"):
        shutil.copy(ROOT / "assets/scenes/ycb" / f, tmp_path / f)
    (tmp_path / "o.toml").write_text(text.replace("count = 20", "count = 1"))
    with pytest.raises(FileNotFoundError, match="python -m benchmarks.target_visibility"):
        trial_list(load_protocol(tmp_path / "o.toml"))


def test_sideview_protocol_targets_come_from_its_own_eye(ycb_dir, tmp_path):
    """``sideview`` moves its one initial view low to the side, so its targets are the least visible from that
    eye (``[targets] visibility``); figures measured from another eye than the first initial view are refused."""
    from benchmarks.target_visibility import load_visibility

    proto = load_protocol("sideview")
    trials = trial_list(proto)
    side = load_visibility(ROOT / "assets/scenes/ycb", "visibility_side.json", eye=(0.25, -0.4, 0.15))
    pairs = {(t.scene, t.target) for t in trials}
    assert len(trials) == 3 * len(pairs) == 309 and proto.env["initial_eyes"] == [[0.25, -0.4, 0.15]]
    assert all(side[t.scene][t.target] < 0.85 for t in trials)
    assert pairs != {(t.scene, t.target) for t in trial_list(load_protocol("occluded"))}  # another eye, other targets
    text = (ROOT / "benchmarks/protocols/sideview.toml").read_text()
    (tmp_path / "wrong.toml").write_text(text.replace('visibility = "visibility_side.json"', 'visibility = "visibility.json"')
                                         .replace('dir = "assets/scenes/ycb"', f'dir = "{ROOT / "assets/scenes/ycb"}"'))
    with pytest.raises(ProtocolError, match=r"measured from the eye \[0.25, -0.25, 0.45\].*initial view is at \[0.25, -0.4, 0.15\]"):
        trial_list(load_protocol(tmp_path / "wrong.toml"))
    with pytest.raises(ProtocolError, match="targets.visibility belongs to rule"):
        parse_protocol({"protocol": {"name": "x"}, "targets": {"visibility": "v.json"}})
    with pytest.raises(ProtocolError, match="the name of a .json file in the scene folder"):
        parse_protocol({"protocol": {"name": "x"}, "targets": {"rule": "least-visible", "visibility": "../v.json"}})


def test_quick_protocol_trials():
    proto = load_protocol("quick")
    trials = trial_list(proto)
    assert proto.object_set == "procedural" and len(trials) == 4
    assert [t.index for t in trials] == [0, 1, 2, 3]
    assert [t.scene for t in trials] == ["0000", "0001", "0002", "0003"]
    index = json.loads((ROOT / "assets/scenes/procedural/index.json").read_text())["scenes"]
    assert [t.target_name for t in trials] == [e["target"] for e in index[:4]]  # the scenes' own targets
    assert [t.seed for t in trials] == [trial_seed(0, t.scene_seed, t.target, 0) for t in trials]
    assert protocol_hash(proto, trials) == protocol_hash(load_protocol("quick"), trial_list(load_protocol("quick")))


def test_paper_protocols(ycb_dir):
    p400, p100 = load_protocol("paper400"), load_protocol("paper100")
    t400, t100 = trial_list(p400), trial_list(p100)
    assert len(t400) == 400 and len(t100) == 100
    assert t100 == t400[:100]  # same scenes, targets and seeds: paper100 is paper400's first repetition
    scenes = sorted({t.scene for t in t400})
    assert scenes == [f"{i:04d}" for i in range(20)]
    index = {e["file"][:4]: e["target"] for e in json.loads((ROOT / "assets/scenes/ycb/index.json").read_text())["scenes"]}
    for s in scenes:
        mine = [t for t in t100 if t.scene == s]
        assert len({t.target for t in mine}) == 5 and mine[0].target_name == index[s]  # own target first
        assert [t.target for t in t400 if t.scene == s and t.repeat == 3] == [t.target for t in mine]
    assert len({t.seed for t in t400}) == 400
    h400 = trial_hashes(p400, t400)
    assert trial_hashes(p100, t100) == h400[:100] and len(set(h400)) == 400  # shared trials, and only those


def test_target_rule_by_hand():
    class Obj:
        def __init__(self, name):
            self.name = name

    class FakeScene:
        objects = [Obj("small_a"), Obj("big"), Obj("small_b"), Obj("small_c"), Obj("huge")]
        target, seed = 1, 7

    sides = {"small_a": 0.05, "big": 0.2, "small_b": 0.03, "small_c": 0.07, "huge": 0.3}

    def extents(name):
        return (sides[name], 0.5, 0.5)

    t = choose_targets(FakeScene, 3, 0, 0.075, extents)
    assert t[0] == 1 and set(t[1:]) <= {0, 2, 3} and len(set(t)) == 3  # own target, then graspable ones
    assert choose_targets(FakeScene, 3, 0, 0.075, extents) == t
    everything = choose_targets(FakeScene, 5, 0, 0.075, extents)
    assert everything[0] == 1 and set(everything[1:4]) == {0, 2, 3} and everything[4] == 4  # large ones last


@pytest.mark.parametrize("text, match", [
    ('[protocol]\nname = "x"\nsede = 1\n', r"unknown key\(s\) 'sede' \(did you mean 'seed'\?\) in \[protocol\]; allowed keys: \['name', 'description', 'seed'\]"),
    ('[protocol]\nname = "x"\n[scene]\n', r"unknown key\(s\) 'scene' \(did you mean 'scenes'\?\) in the protocol's top level"),
    ('[protocol]\nname = "x"\n[env]\nview_budjet = 3\n', r"'view_budjet' \(did you mean 'view_budget'\?\) in \[env\]; allowed keys: \['num_initial_views'"),
    ('[protocol]\ndescription = "no name"\n', r"protocol.name is required"),
    ('[protocol]\nname = "a b"\n', r"protocol.name must be"),
    ('[protocol]\nname = "x"\nseed = -1\n', r"protocol.seed must be an integer in \[0, 4294967295\], got -1"),
    ('[protocol]\nname = "x"\n[scenes]\nobject_set = "ycbb"\n', r"scenes.object_set must be one of \['procedural', 'ycb'\], got 'ycbb' \(did you mean 'ycb'\?\)"),
    ('[protocol]\nname = "x"\n[scenes]\ncount = 2\nids = [0]\n', r"scenes.count and scenes.ids exclude each other"),
    ('[protocol]\nname = "x"\n[scenes]\ncount = "4"\n', r"scenes.count must be an integer >= 1, got '4' \(str\)"),
    ('[protocol]\nname = "x"\n[scenes]\ncount = 99\n', r"scenes.count = 99 but .* has only 10 scenes"),
    ('[protocol]\nname = "x"\n[scenes]\nids = [0, 42]\n', r"scenes.ids \[42\] are not in"),
    ('[protocol]\nname = "x"\n[scenes]\ndir = "no/such/dir"\n', r"scenes.dir 'no/such/dir': no scene folder with an index.json"),
    ('[protocol]\nname = "x"\n[targets]\nper_scene = 11\n', r"targets.per_scene must be an integer in \[1, 10\], got 11"),
    ('[protocol]\nname = "x"\n[targets]\nmax_min_extent = 0\n', r"targets.max_min_extent must be a finite number > 0.0"),
    ('[protocol]\nname = "x"\n[trials]\nper_target = 0\n', r"trials.per_target must be an integer >= 1, got 0"),
    ('[protocol]\nname = "x"\n[env]\nrenderer = "opengl"\n', r"env.renderer must be one of \['tiny', 'egl'\], got 'opengl'"),
    ('[protocol]\nname = "x"\n[env]\nview_budget = -1\n', r"\[env\]: view_budget must be an integer in \[0, 128\], got -1"),
    ('[protocol]\nname = "x"\n[env]\nimage_size = 64\n', r"\[env\]: image_size must be an int in \[256, 1024\]"),
    ('[protocol]\nname = "x"\n[env]\nnum_initial_views = 1\ninitial_eyes = [[0.2, -0.35]]\n',
     r"\[env\]: initial_eyes must be 1 camera position\(s\) \(x, y, z\)"),
    ('[protocol]\nname = "x"\n[env]\ninitial_eyes = [[0.2, -0.35, 0.2]]\n', r"\[env\]: initial_eyes must be 2 camera"),
    ('scenes = 3\n[protocol]\nname = "x"\n', r"\[scenes\] must be a table"),
    ('[protocol\nname = "x"\n', r"not valid TOML"),
])
def test_protocol_errors_name_the_field(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ProtocolError, match=match):
        load_protocol(path)


def test_a_protocol_moves_its_initial_view(tmp_path):
    """``[env] initial_eyes`` reaches the env's settings (and the protocol's hash, which the paper protocols keep)."""
    path = tmp_path / "side.toml"
    path.write_text('[protocol]\nname = "side"\n[env]\nnum_initial_views = 1\ninitial_eyes = [[0.2, -0.35, 0.2]]\n')
    proto = load_protocol(path)
    from activegrasp_env.env_config import EnvConfig

    kw = proto.env_kwargs()
    assert EnvConfig.merge(**kw).protocol().initial_eyes == ((0.2, -0.35, 0.2),)
    plain = tmp_path / "plain.toml"
    plain.write_text('[protocol]\nname = "side"\n[env]\nnum_initial_views = 1\n')
    assert protocol_hash(proto, trial_list(proto)) != protocol_hash(load_protocol(plain), trial_list(load_protocol(plain)))


def test_protocol_names_and_paths(tmp_path):
    with pytest.raises(ProtocolError, match=r"unknown protocol 'paper40' \(did you mean 'paper400'\?\); shipped protocols: \['occluded', 'occluded-train', 'oneview', 'paper100', 'paper400', 'quick', 'sideview', 'sideview-train'\]"):
        load_protocol("paper40")
    with pytest.raises(ProtocolError, match="does not exist"):
        load_protocol(tmp_path / "missing.toml")
    # a user file elsewhere: its relative scene folder resolves in the project root
    proto = load_protocol(_protocol_file(tmp_path, "mine", [3, 1], view_budget=1))
    assert [t.scene for t in trial_list(proto)] == ["0003", "0001"] and proto.view_budget == 1
    assert parse_protocol({"protocol": {"name": "d"}}).object_set == "procedural"


# ----------------------------------------------------------------------------------------------------------- methods
def test_method_names():
    m = parse_method("random10+ebm", check_files=False)
    assert (m.selector, m.grasp, m.extra_views, m.view_budget(2)) == ("random", "ebm", 8, 10)
    assert parse_method("fisherrf+antipodal").selector == "fisherrf"
    user = parse_method(f"{__name__}:FlakySelector+{__name__}:ConstantGraspPolicy")
    assert user.selector.endswith(":FlakySelector") and user.extra_views == 0
    default = parse_method("activegrasp", check_files=False)  # no grasp policy: the benchmark's default
    assert (default.name, default.grasp) == ("activegrasp+ebm-v2-centred", "ebm-v2-centred")  # grasp model v2
    assert parse_methods(["random10 + ebm-centred"], check_files=False)[0].name == "random10+ebm-centred"  # v1 by name
    with pytest.raises(MethodError, match="given more than once"):
        parse_methods(["random", "random+ebm-v2-centred"], check_files=False)


@pytest.mark.parametrize("spec, match", [
    ("", r"at most one '\+'"),
    ("random+antipodal+ebm", r"at most one '\+'; without one the grasp policy is 'ebm-v2-centred'"),
    ("+antipodal", r"both the view selector and the grasp policy"),
    ("randm+antipodal", r"unknown view selector 'randm' \(did you mean 'random'"),
    ("fisher+ebm", r"unknown view selector 'fisher' \(did you mean 'fisherrf'"),
    ("random+antipodl", r"unknown grasp policy 'antipodl' \(did you mean 'antipodal'"),
    ("random+ebm-uncalibratd", r"did you mean 'ebm-uncalibrated'"),
    ("no_such_pkg.mod:Sel+antipodal", r"module 'no_such_pkg.mod' not found"),
    (f"{__name__}:NotASelector+antipodal", r"does not subclass policies.views.ViewSelector"),
    (f"random+{__name__}:FlakySelector", r"does not subclass policies.grasping.GraspPolicy"),
    (f"random+{__name__}:ConstantGrasp", r"has no attribute 'ConstantGrasp' \(did you mean 'ConstantGraspPolicy'\?\)"),
])
def test_method_errors(spec, match):
    with pytest.raises(MethodError, match=match):
        parse_method(spec)


def test_method_list_and_missing_checkpoints():
    with pytest.raises(MethodError, match="given more than once"):
        parse_methods(["random+antipodal", "random+antipodal"])
    from policies.grasping.registry import MODELS_DIR, make_grasp_policy

    for name, file in (("ebm-uncalibrated", "ebm_uncalibrated.pt"), ("ebm", "ebm.pt"), ("ebm-ycbcal", "ebm_ycbcal.pt")):
        if not (MODELS_DIR / file).is_file():
            with pytest.raises(FileNotFoundError, match=f"needs the checkpoint .*{file}"):
                parse_method(f"random+{name}")
            with pytest.raises(FileNotFoundError, match=file):
                make_grasp_policy(name)


def test_grasp_policy_registry():
    from policies.grasping.antipodal import AntipodalGraspPolicy
    from policies.grasping.registry import (GraspPolicyNotFoundError, available_grasp_policies, make_grasp_policy,
                                            register_grasp_policy, unregister_grasp_policy)

    assert {"antipodal", "ebm", "ebm-uncalibrated", "ebm-ycbcal", "ebm-centred"} <= set(available_grasp_policies())
    assert make_grasp_policy("ebm-centred").centring is not None and make_grasp_policy("ebm").centring is None
    # the YCB-calibrated file: the shipped weights and energy, another calibration temperature only
    import torch

    from policies.grasping.ebm.policy import DEFAULT_CHECKPOINT, load_model

    ycb, base = make_grasp_policy("ebm-ycbcal").model, load_model(DEFAULT_CHECKPOINT)
    assert all(torch.equal(a, b) for a, b in zip(ycb.state_dict().values(), base.state_dict().values()))
    assert ycb.calibration_temperature > base.calibration_temperature > 1.0
    assert isinstance(make_grasp_policy("antipodal"), AntipodalGraspPolicy)
    assert isinstance(make_grasp_policy(f"{__name__}:ConstantGraspPolicy"), ConstantGraspPolicy)
    with pytest.raises(GraspPolicyNotFoundError, match=r"unknown grasp policy 'antipodall' \(did you mean 'antipodal'\?\); allowed names"):
        make_grasp_policy("antipodall")
    with pytest.raises(TypeError, match="does not subclass"):
        make_grasp_policy(f"{__name__}:NotASelector")
    register_grasp_policy("nothing", ConstantGraspPolicy)
    try:
        assert isinstance(make_grasp_policy("nothing"), ConstantGraspPolicy)
        with pytest.raises(ValueError, match="already registered"):
            register_grasp_policy("nothing", ConstantGraspPolicy)
    finally:
        unregister_grasp_policy("nothing")


def test_jsonable():
    x = jsonable({"a": np.float32(0.5), "b": np.int64(3), "c": np.array([[1, 2]]), "d": (np.bool_(True), float("nan")),
                  3: Path("p")})
    assert x == {"a": 0.5, "b": 3, "c": [[1, 2]], "d": [True, None], "3": "p"}
    assert type(x["b"]) is int and type(x["a"]) is float
    json.dumps(x, allow_nan=False)


def test_ray_backend_without_ray_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if it were not installed
    with pytest.raises(ImportError, match=r'pip install "activegrasp\[ray\]"'):
        run("quick", ["random+antipodal"], tmp_path, backend="ray", progress=False)


def test_results_file_lock_and_mixing(tmp_path):
    with ResultsFile(tmp_path / "quick.jsonl"):
        with pytest.raises(ResultsLocked, match="being written by another run"):
            ResultsFile(tmp_path / "quick.jsonl")
        with pytest.raises(RunError, match="being written by another run"):
            run("quick", ["random+antipodal"], tmp_path, progress=False)
    (tmp_path / "quick.jsonl").write_text(json.dumps({"protocol": "quick", "protocol_hash": "0" * 16, "version": "0.1.0",
                                                      "method": "random+antipodal", "trial": 0, "outcome": "fail"}) + "\n")
    with pytest.raises(RunError, match="never mixed: use another --out"):
        run("quick", ["random+antipodal"], tmp_path, progress=False)


# ------------------------------------------------------------------------------------------------- simulator runs
@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    from benchmarks.records import sitting_code_revision

    out = tmp_path_factory.mktemp("quick1")
    # the revision the runner records (looked up once per process): a commit landing later in a long test session
    # must not fail the check below
    _REVISION_AT_RUN.append(sitting_code_revision())
    summary = run("quick", ["random+antipodal"], out, workers=1, progress=False)
    return summary


_REVISION_AT_RUN: list = []


def test_quick_protocol_end_to_end(quick_run):
    s = quick_run
    assert s.ran == 4 and s.skipped == 0 and len(s.records) == 4
    lines = s.path.read_text().splitlines()
    assert len(lines) == 4 and s.path.read_text().endswith("\n")
    for line, r in zip(lines, s.records):
        assert json.loads(line) == r  # plain JSON: no NaN, no numpy
        assert r["protocol"] == "quick" and r["method"] == "random+antipodal" and r["version"] == "0.1.0"
        assert r["outcome"] in OUTCOMES, (r["outcome"], r.get("traceback"))
        assert r["renderer"] == "tiny" and r["p_success"] is None  # the antipodal policy has no probabilities
        assert len(r["views"]) == 2 and r["views_taken"] == 2 + 2 - len(r["view_rejections"])
        assert r["camera_path_length"] > 0 and isinstance(r["seed"], int)
        assert set(r["timings"]) == {"setup", "reset", "select", "view_step", "grasp_decision", "grasp_execution"}
        assert len(r["timings"]["select"]) == 2 and r["wall_s"] > 0
    assert sorted(r["trial"] for r in s.records) == [0, 1, 2, 3]
    again = run("quick", ["random+antipodal"], s.path.parent, workers=1, progress=False)
    assert again.ran == 0 and again.skipped == 4 and len(again.path.read_text().splitlines()) == 4
    md = rp.markdown_report(s.records)
    k = sum(r["outcome"] == "success" for r in s.records)
    assert f"| random+antipodal | 4 | {k} |" in md
    out = s.path.parent / "report"
    assert rp.main([str(s.path.parent), "--out", str(out)]) == 0
    assert {"quick.md", "quick.csv", "quick_pairs.csv", "quick_sr.png", "quick_times.png"} <= {f.name for f in out.iterdir()}


def test_reuse_copies_shared_trials_of_another_protocol(quick_run, tmp_path):
    """A protocol with quick's 4 trials as its first repetition (and 4 more) takes those 4 records from quick's
    results instead of running them; one of them run afresh gives the same record (the reuse is sound)."""
    text = _protocol_file(tmp_path, "quick2", [0, 1, 2, 3]).read_text().replace("per_target = 1", "per_target = 2")
    proto = tmp_path / "quick2.toml"
    proto.write_text(text + "".join(f"{k} = {json.dumps(v)}\n" for k, v in load_protocol("quick").to_dict()["env"].items()))
    src = {r["trial"]: r for r in quick_run.records}
    s = run(proto, ["random+antipodal"], tmp_path / "res", workers=0, progress=False, limit=0, reuse=[quick_run.path.parent])
    assert (s.reused, s.ran, len(s.records)) == (4, 0, 4)
    for r in s.records:
        a = src[r["trial"]]
        assert r["reused_from"] == {"protocol": "quick", "protocol_hash": a["protocol_hash"], "trial": a["trial"]}
        assert r["protocol"] == "quick2" and r["protocol_trials"] == 8 and r["trial_hash"] == a["trial_hash"]
        same = ("seed", "scene", "target", "outcome", "reason", "views", "camera_path_length", "sim_time", "timings")
        assert {k: r[k] for k in same} == {k: a[k] for k in same}
    log = json.loads((tmp_path / "res" / "quick2.runs.jsonl").read_text().splitlines()[-1])
    assert (log["reused"], log["ran"]) == (4, 0)
    assert "4 from `quick`" in rp.markdown_report(s.records)
    again = run(proto, ["random+antipodal"], tmp_path / "res", workers=0, progress=False, limit=0, reuse=[quick_run.path])
    assert (again.reused, again.skipped) == (0, 4)  # already in the file: never copied twice
    # the same protocol's rows in another folder (a study's rows promoted into the leaderboard's folder)
    same = run("quick", ["random+antipodal"], tmp_path / "promoted", workers=0, progress=False, limit=0,
               reuse=[quick_run.path.parent])
    assert (same.reused, same.ran) == (4, 0)
    assert all(r["reused_from"]["protocol"] == "quick" and {k: r[k] for k in ("trial", "outcome", "views", "trial_hash")}
               == {k: src[r["trial"]][k] for k in ("trial", "outcome", "views", "trial_hash")} for r in same.records)
    fresh = run(proto, ["random+antipodal"], tmp_path / "fresh", workers=0, progress=False, limit=1)
    (f,) = fresh.records
    assert "reused_from" not in f and f["trial"] == 0
    ignore = {"protocol", "protocol_hash", "protocol_trials", "reused_from", *WALL_KEYS}
    assert {k: v for k, v in f.items() if k not in ignore} == {k: v for k, v in s.records[0].items() if k not in ignore}
    with pytest.raises(RunError, match="no such results file or folder"):
        run(proto, ["random+antipodal"], tmp_path / "res", progress=False, reuse=[tmp_path / "nowhere"])
    other = tmp_path / "study"
    other.mkdir()
    (other / "isolated.jsonl").write_text(json.dumps({"policy": "v2", "outcome": "success"}) + "\n")
    with pytest.raises(RunError, match=r"isolated.jsonl is not a results file, so name the <protocol>.jsonl files"):
        run(proto, ["random+antipodal"], tmp_path / "res", progress=False, reuse=[other])


def test_records_say_where_they_came_from_and_reuse_keeps_to_one_host(quick_run, tmp_path, capsys):
    """Every record carries its host facts; --reuse copies only records of a bit-compatible host (unless told
    otherwise), a resume on another host is warned about, and the report lists the hosts."""
    here = host_facts_for(1)  # this host, as a worker with one torch thread records it
    for r in quick_run.records:
        assert r["host_facts"]["bits_key"] == record_bits_key(r)
        assert {k: v for k, v in r["host_facts"].items() if k != "torch_threads"} == \
               {k: v for k, v in here.items() if k != "torch_threads"}
        assert r["host_facts"]["torch_threads"] == 1  # the runner's default: one torch thread per worker
    log = json.loads((quick_run.path.parent / "quick.runs.jsonl").read_text().splitlines()[0])
    assert log["host_facts"]["bits_key"] == quick_run.records[0]["host_facts"]["bits_key"]
    assert log["code_revision"] == _REVISION_AT_RUN[-1]
    assert log["code_revision"] is None or len(log["code_revision"]) >= 40
    # a donor file "from another host": the same records with other host facts
    other = {**quick_run.records[0]["host_facts"], "cpu_vendor": "OtherVendor", "aten_capability": "DEFAULT"}
    other["bits_key"] = bits_key(other)
    donor = tmp_path / "donor" / "quick.jsonl"
    donor.parent.mkdir()
    donor.write_text("".join(json.dumps({**r, "host_facts": other}) + "\n" for r in quick_run.records))
    text = _protocol_file(tmp_path, "quick2", [0, 1, 2, 3]).read_text().replace("per_target = 1", "per_target = 2")
    proto = tmp_path / "quick2.toml"
    proto.write_text(text + "".join(f"{k} = {json.dumps(v)}\n" for k, v in load_protocol("quick").to_dict()["env"].items()))
    capsys.readouterr()
    s = run(proto, ["random+antipodal"], tmp_path / "res", workers=0, progress=False, limit=0, reuse=[donor])
    assert s.reused == 0 and "4 of 4 reusable records come from another host" in capsys.readouterr().err
    s = run(proto, ["random+antipodal"], tmp_path / "res", workers=0, progress=False, limit=0, reuse=[donor],
            reuse_across_hosts=True)
    assert s.reused == 4 and all(r["host_facts"] == other for r in s.records)
    # resuming that file here: warned, and the new record keeps this host's facts
    s = run(proto, ["random+antipodal"], tmp_path / "res", workers=0, progress=False, limit=1)
    err = capsys.readouterr().err
    assert "4 record(s) already there come from 1 other or unrecorded host(s)" in err, err
    assert s.ran == 1 and s.records[-1]["host_facts"]["bits_key"] == here["bits_key"] != other["bits_key"]
    md = rp.markdown_report(s.records)
    assert f"[{other['bits_key']}]" in md and f"[{here['bits_key']}]" in md and "OtherVendor" in md
    assert "unrecorded host" in rp.markdown_report([{k: v for k, v in r.items() if k != "host_facts"} for r in s.records])


def test_kill_minus_9_and_resume(tmp_path):
    proto = _protocol_file(tmp_path, "killme", [4, 5, 6])
    out = tmp_path / "res"
    cmd = [sys.executable, "-m", "benchmarks.runner", "--protocol", str(proto), "--methods", "random+antipodal",
           "--out", str(out), "--workers", "1", "--no-progress", "--no-table"]
    proc = subprocess.Popen(cmd, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    path = out / "killme.jsonl"
    heartbeat = out / "killme.sitting.json"
    try:
        deadline = time.time() + 150
        while time.time() < deadline and proc.poll() is None:
            if heartbeat.exists() and json.loads(heartbeat.read_text())["ran"] >= 1:
                break
            time.sleep(0.2)
        assert proc.poll() is None, f"the run ended before it was killed: {proc.stderr.read().decode()[-2000:]}"
        os.killpg(proc.pid, signal.SIGKILL)  # the runner and its worker, mid-run
    finally:
        proc.wait(timeout=30)
        proc.stderr.close()
    first = path.read_text().splitlines()
    assert 1 <= len(first) < 3
    with open(path, "a") as f:  # as if the kill had come in the middle of writing a line
        f.write('{"protocol": "killme", "method": "random+antipodal", "trial": 2, "outc')
    summary = run(proto, ["random+antipodal"], out, workers=1, progress=False)
    lines = path.read_text().splitlines()
    assert lines[: len(first)] == first  # what was there is kept as it was
    assert summary.ran == 3 - len(first) and summary.skipped == len(first)
    keys = [(json.loads(x)["method"], json.loads(x)["trial"]) for x in lines]
    assert sorted(keys) == [("random+antipodal", i) for i in range(3)]  # none lost, none twice
    assert all(json.loads(x)["outcome"] in OUTCOMES for x in lines)
    # The killed sitting is logged by the next one from its heartbeat, up to its last finished trial.
    killed, resumed = [json.loads(x) for x in (out / "killme.runs.jsonl").read_text().splitlines()]
    assert killed["recovered"] is True and killed["interrupted"] is True and killed["wall_s"] > 0
    assert 1 <= killed["ran"] <= len(first)
    assert resumed["ran"] == summary.ran and "interrupted" not in resumed
    assert not heartbeat.exists()
    assert "(killed; to its last trial)" in rp.sittings_markdown([killed])


def test_workers_exit_when_the_runner_alone_is_killed(tmp_path):
    """SIGKILL to the runner's process only (not its group, as a scheduler may do): its workers end within seconds,
    not after the trial in flight."""
    proto = _protocol_file(tmp_path, "orphans", [4, 5, 6, 7])
    out = tmp_path / "res"
    cmd = [sys.executable, "-m", "benchmarks.runner", "--protocol", str(proto), "--methods", "random+antipodal",
           "--out", str(out), "--workers", "2", "--no-progress", "--no-table"]
    proc = subprocess.Popen(cmd, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline, children = time.time() + 120, []
        while time.time() < deadline and proc.poll() is None and len(children) < 2:
            children = [int(c) for c in Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()]
            children = [c for c in children if "activegrasp-bench-worker" in _cmdline(c) or "spawn_main" in _cmdline(c)]
            time.sleep(0.2)
        assert len(children) == 2, "the workers did not start"
        heartbeat = out / "orphans.sitting.json"
        while time.time() < deadline and not (heartbeat.exists() and json.loads(heartbeat.read_text())["ran"] >= 1):
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGKILL)  # both workers are now in a trial (of about 10 s)
        proc.wait(timeout=10)
        deadline = time.time() + 4
        while time.time() < deadline and any(Path(f"/proc/{c}").exists() and "spawn_main" in _cmdline(c) for c in children):
            time.sleep(0.2)
        alive = [c for c in children if Path(f"/proc/{c}").exists() and "spawn_main" in _cmdline(c)]
        assert not alive, f"workers {alive} outlived the runner"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def test_a_trial_that_raises_is_recorded_and_the_others_go_on(tmp_path, monkeypatch):
    proto = _protocol_file(tmp_path, "flaky", [7, 8])
    trials = trial_list(load_protocol(proto))
    monkeypatch.setenv("ACTIVEGRASP_TEST_RAISE_SEED", str(trials[0].seed))  # the spawned worker inherits it
    method = f"{__name__}:FlakySelector+antipodal"
    s = run(proto, [method], tmp_path / "res", workers=1, progress=False)
    by_trial = {r["trial"]: r for r in s.records}
    bad, good = by_trial[0], by_trial[1]
    assert bad["outcome"] == "error" and bad["error_stage"] == "select"
    assert bad["reason"] == "RuntimeError: deliberate failure of FlakySelector"
    assert "Traceback (most recent call last)" in bad["traceback"] and "FlakySelector" in bad["traceback"]
    assert bad["p_success"] is None and bad["timings"]["reset"] > 0
    assert good["outcome"] in OUTCOMES and len(good["views"]) == 2
    again = run(proto, [method], tmp_path / "res", workers=1, progress=False)
    assert again.ran == 0  # an error is a finished trial: never run twice (unless --retry-errors)
    md = rp.markdown_report(again.records)
    assert "| Error |" in md and "Error trials are left out of SR" in md


def test_an_interrupted_sitting_is_logged(tmp_path, monkeypatch):
    """Ctrl-C in the second trial: the first trial's record stays and the sitting's line says it was interrupted."""
    proto = _protocol_file(tmp_path, "ctrlc", [7, 8])
    trials = trial_list(load_protocol(proto))
    monkeypatch.setenv("ACTIVEGRASP_TEST_RAISE_SEED", str(trials[1].seed))
    with pytest.raises(KeyboardInterrupt):
        run(proto, [f"{__name__}:InterruptingSelector+antipodal"], tmp_path / "res", workers=0, progress=False)
    (line,) = [json.loads(x) for x in (tmp_path / "res" / "ctrlc.runs.jsonl").read_text().splitlines()]
    assert line["interrupted"] is True and line["ran"] == 1 and line["wall_s"] > 0
    assert [json.loads(x)["trial"] for x in (tmp_path / "res" / "ctrlc.jsonl").read_text().splitlines()] == [0]
    assert "(interrupted)" in rp.sittings_markdown([line])


def test_ctrl_c_on_the_command_line_says_how_to_resume(tmp_path, monkeypatch, capsys):
    """The CLI turns Ctrl-C into a message and exit 130, not a traceback; the finished trial is kept."""
    from benchmarks.runner import main

    proto = _protocol_file(tmp_path, "ctrlc", [7, 8])
    trials = trial_list(load_protocol(proto))
    monkeypatch.setenv("ACTIVEGRASP_TEST_RAISE_SEED", str(trials[1].seed))
    out = tmp_path / "res"
    code = main(["--protocol", str(proto), "--methods", f"{__name__}:InterruptingSelector+antipodal", "--out", str(out),
                 "--workers", "0", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 130 and "interrupted" in err and "same command resumes" in err and str(out) in err
    assert len((out / "ctrlc.jsonl").read_text().splitlines()) == 1


class TerminatingSelector(InterruptingSelector):
    """Random views, except a SIGTERM to this process on the trial whose seed is $ACTIVEGRASP_TEST_RAISE_SEED."""

    def select(self, observation):
        if str(self._seed) == os.environ.get("ACTIVEGRASP_TEST_RAISE_SEED"):
            os.kill(os.getpid(), signal.SIGTERM)
        return RandomViewSelector.select(self, observation)


def test_sigterm_on_the_command_line_stops_like_ctrl_c(tmp_path, monkeypatch, capsys):
    """``kill`` (SIGTERM) stops the CLI in order: exit 143, the finished trial kept, the sitting logged as
    interrupted, and SIGTERM's handler restored afterwards."""
    from benchmarks.runner import main

    proto = _protocol_file(tmp_path, "term", [7, 8])
    trials = trial_list(load_protocol(proto))
    monkeypatch.setenv("ACTIVEGRASP_TEST_RAISE_SEED", str(trials[1].seed))
    out = tmp_path / "res"
    before = signal.getsignal(signal.SIGTERM)
    code = main(["--protocol", str(proto), "--methods", f"{__name__}:TerminatingSelector+antipodal", "--out", str(out),
                 "--workers", "0", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 143 and "terminated (SIGTERM)" in err and "same command resumes" in err
    assert len((out / "term.jsonl").read_text().splitlines()) == 1
    (sitting,) = [json.loads(line) for line in (out / "term.runs.jsonl").read_text().splitlines()]
    assert sitting["interrupted"] and sitting["ran"] == 1
    assert signal.getsignal(signal.SIGTERM) == before


@pytest.mark.slow
def test_one_and_two_workers_give_identical_records(quick_run, tmp_path):
    # two trials over two worker processes, one each: the same records as the one-worker run's
    two = run("quick", ["random+antipodal"], tmp_path, workers=2, progress=False, limit=2)
    assert two.ran == 2 and two.workers == 2
    ref = _strip(quick_run.records)
    got = _strip(two.records)
    assert len(got) == 2 and got == {k: ref[k] for k in got}


@pytest.mark.slow
def test_ray_backend_on_a_local_instance(quick_run, tmp_path, monkeypatch):
    try:
        import ray
    except ImportError:
        pytest.skip('ray is not installed (the optional extra: pip install "activegrasp[ray]")')
    # Ray starts its workers at niceness 15: on a loaded 2-core machine (the other test process, other jobs) the
    # actor starved, 2 trials took 137-640 s instead of 26 s. Same records either way.
    monkeypatch.setenv("RAY_worker_niceness", "0")
    ray.init(num_cpus=1, include_dashboard=False, logging_level="WARNING")
    try:
        s = run("quick", ["random+antipodal"], tmp_path, workers=1, backend="ray", progress=False, limit=2)
    finally:
        ray.shutdown()
    assert s.ran == 2 and s.backend == "ray"
    ref = _strip(quick_run.records)
    got = _strip(s.records)
    assert got == {k: ref[k] for k in got}  # the same records as the process backend


@pytest.mark.slow
def test_ebm_method_records_the_probability_of_the_executed_grasp(quick_run, tmp_path):
    from policies.grasping.registry import MODELS_DIR

    if not (MODELS_DIR / "ebm.pt").is_file():
        pytest.skip(f"no shipped grasp model at {MODELS_DIR / 'ebm.pt'}")
    import hashlib

    s = run("quick", ["random+ebm"], tmp_path, workers=0, progress=False, limit=2)
    r = s.records[0]
    assert r["outcome"] in OUTCOMES, r.get("traceback")
    if r["executed_index"] >= 0:
        assert 0.0 <= r["p_success"] <= 1.0
    else:
        assert r["p_success"] is None
    # which file made the record, whatever the registry called it; nothing for a policy without a model file
    assert r["grasp_model_sha256"] == hashlib.sha256((MODELS_DIR / "ebm.pt").read_bytes()).hexdigest()
    assert all(a["grasp_model_sha256"] is None for a in quick_run.records)  # random+antipodal


# ------------------------------------------------------------------------------------------- the report, by hand
def _rec(method, trial, outcome, p=None, **kw):
    r = {"protocol": "hand", "protocol_hash": "h" * 16, "protocol_trials": 6, "version": "0.1.0", "renderer": "tiny",
         "method": method, "trial": trial, "outcome": outcome, "p_success": p, "wall_s": 2.0,
         "timings": {"reset": 1.0, "select": [0.1, 0.2], "view_step": [0.25, 0.25], "grasp_decision": 0.5,
                     "grasp_execution": 0.25}}
    r.update(kw)
    return r


HAND = [  # method A: 6 trials, 3 successes (one trial an error); method B: 5 trials, 1 success
    _rec("A", 0, "success", 0.9), _rec("A", 1, "fail", 0.9), _rec("A", 2, "success", 0.2), _rec("A", 3, "success", 0.2),
    _rec("A", 4, "invalid"), _rec("A", 5, "error", traceback="Traceback ..."),
    _rec("B", 0, "drop"), _rec("B", 1, "fail"), _rec("B", 2, "fail"), _rec("B", 3, "success"), _rec("B", 4, "fail"),
]


def test_report_numbers_by_hand(tmp_path):
    folder = tmp_path / "hand"
    folder.mkdir()
    path = folder / "hand.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in HAND) + '{"protocol": "hand", "meth')  # a cut last line
    records = rp.load([folder])["hand"]
    assert len(records) == 11
    a, b = rp.summarize(records)
    assert (a.trials, a.success, a.drop, a.fail, a.invalid, a.error) == (6, 3, 0, 1, 1, 1)
    assert a.sr == pytest.approx(3 / 5)
    # Wilson, 3 of 5: centre (0.6 + 1.96^2/10) / (1 + 1.96^2/5), half 1.96 sqrt(0.24/5 + 1.96^2/100) / (1 + 1.96^2/5)
    assert (a.sr_low, a.sr_high) == pytest.approx((0.23072, 0.88238), abs=1e-4)
    # ECE, 15 bins: {0.9, 0.9} -> bin 13 (accuracy 1/2, gap 0.4), {0.2, 0.2} -> bin 3 (accuracy 1, gap 0.8)
    assert a.ece_n == 4 and a.ece == pytest.approx(0.5 * 0.4 + 0.5 * 0.8)
    assert (b.trials, b.success, b.drop, b.fail, b.invalid, b.error, b.ece_n) == (5, 1, 1, 3, 0, 0, 0)
    assert math.isnan(b.ece)
    assert (b.sr_low, b.sr_high) == pytest.approx((0.03622, 0.62447), abs=1e-4)  # Wilson, 1 of 5
    assert a.times["reset"] == 1.0 and a.times["select"] == pytest.approx(0.3) and a.times["view_step"] == 0.5
    assert a.times["total"] == 2.0
    # McNemar on trials 0-4 (A's error on 5 is left out): only A succeeds on 0 and 2; only B on none; both on 3
    (pair,) = rp.paired_comparisons(records)
    assert (pair.a, pair.b, pair.paired, pair.only_a, pair.only_b, pair.both) == ("A", "B", 5, 2, 0, 1)
    assert pair.p_value == pytest.approx(0.5)  # 2 * P(X <= 0), X ~ Bin(2, 1/2) = 2 * 1/4
    # +40 points on 5 trials, 2 discordant: no split of <= 5 discordant pairs reaches p <= 0.05, so nothing is
    # detectable and the tie-or-not is underpowered
    assert (pair.difference, pair.discordance) == (pytest.approx(0.4), pytest.approx(0.4))
    assert math.isnan(pair.detectable) and pair.underpowered

    assert rp.mcnemar_exact(0, 6) == pytest.approx(2 / 64) and rp.mcnemar_exact(3, 3) == 1.0
    assert rp.mcnemar_exact(1, 9) == pytest.approx(2 * 11 / 1024)
    assert all(math.isnan(x) for x in rp.wilson(0, 0))
    assert rp.wilson(10, 10)[1] == pytest.approx(1.0) and rp.wilson(0, 10)[0] == 0.0

    out = tmp_path / "out"
    assert rp.main([str(folder), "--out", str(out)]) == 0
    md = (out / "hand.md").read_text()
    assert "| A | 6 | 3 | 0 | 1 | 1 | 1 | 60.0 % | 23.1 % - 88.2 % | 0.600 | 4 |" in md
    assert "| B | 5/6 | 1 | 1 | 3 | 0 | 0 | 20.0 % | 3.6 % - 62.4 % | - | 0 |" in md  # 5 of the 6 trials run
    assert "| A | B | 5 | 2 | 0 | 1 | +40.0 pts | 0.5 | - | underpowered |" in md
    import csv

    rows = list(csv.DictReader((out / "hand.csv").read_text().splitlines()))
    assert [r["method"] for r in rows] == ["A", "B"] and float(rows[0]["sr"]) == pytest.approx(0.6)
    assert float(rows[0]["ece"]) == pytest.approx(0.6) and rows[1]["ece"] == ""
    pairs = list(csv.DictReader((out / "hand_pairs.csv").read_text().splitlines()))
    assert float(pairs[0]["p_value"]) == pytest.approx(0.5)
    assert {"hand_sr.png", "hand_reliability.png", "hand_times.png"} <= {f.name for f in out.iterdir()}


def test_report_times_are_medians_so_a_paused_trial_does_not_move_them():
    # three trials of 2 s, one of 800 s (its run suspended for 13 minutes during the grasp decision)
    slow = {"reset": 1.0, "select": [0.1, 0.2], "view_step": [0.25, 0.25], "grasp_decision": 798.5, "grasp_execution": 0.25}
    recs = [_rec("A", i, "success") for i in range(3)] + [_rec("A", 3, "success", wall_s=800.0, timings=slow)]
    (a,) = rp.summarize(recs)
    assert a.times["grasp_decision"] == 0.5 and a.times["total"] == 2.0  # the means would be 200.1 and 201.5
    text = rp.markdown_report(recs)
    assert "Median seconds per trial" in text and "| A | 1.00 | 0.30 | 0.50 | 0.50 | 0.25 | 2.00 |" in text


def test_reliability_panels_wrap_onto_rows(tmp_path):
    """Six methods with p_S: 2 rows of at most 4 reliability diagrams, not one strip of 6."""
    import matplotlib.image

    records = [_rec(m, t, "success" if t % 2 else "fail", 0.3 + 0.1 * t) for m in "ABCDEF" for t in range(4)]
    rp.plot_all(records, tmp_path, "wrap")
    h, w = matplotlib.image.imread(tmp_path / "wrap_reliability.png").shape[:2]
    assert rp.RELIABILITY_COLUMNS == 4
    assert h / w == pytest.approx((2 * 3.4) / (4 * 3.3), rel=0.02)


def _folder(root: Path, name: str, records: list[dict]) -> Path:
    d = root / name
    d.mkdir()
    (d / f"{records[0]['protocol']}.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return d


def test_leaderboard_merges_and_refuses(tmp_path):
    a = _folder(tmp_path, "a", [r for r in HAND if r["method"] == "A"])
    b = _folder(tmp_path, "b", [r for r in HAND if r["method"] == "B"])
    board = tmp_path / "LEADERBOARD.md"
    assert rp.main([str(a), str(b), "--leaderboard", str(board)]) == 0
    text = board.read_text()
    assert text.index("| 1 | A |") < text.index("| 2 | B |") and "hash `hhhhhhhhhhhhhhhh`" in text

    other_version = _folder(tmp_path, "v", [dict(r, version="0.2.0") for r in HAND if r["method"] == "B"])
    with pytest.raises(rp.ReportError, match="refusing to merge runs of different protocols or package versions"):
        rp.merge_for_leaderboard([a, other_version])
    other_proto = _folder(tmp_path, "p", [dict(r, protocol_hash="x" * 16) for r in HAND if r["method"] == "B"])
    with pytest.raises(rp.ReportError, match="refusing to merge"):
        rp.merge_for_leaderboard([a, other_proto])
    with pytest.raises(rp.ReportError, match="method 'A' is in both"):
        rp.merge_for_leaderboard([a, _folder(tmp_path, "a2", [r for r in HAND if r["method"] == "A"])])
    assert rp.main([str(a), str(other_version), "--leaderboard", str(tmp_path / "no.md")]) == 2


def test_report_names_a_file_that_is_not_benchmark_records(tmp_path):
    import benchmarks.report as rp

    folder = tmp_path / "mixed"
    folder.mkdir()
    (folder / "hand.jsonl").write_text("".join(json.dumps(r) + "\n" for r in HAND))
    (folder / "calibration.jsonl").write_text(json.dumps({"seed": 1, "outcome": "success"}) + "\n")
    with pytest.raises(rp.ReportError, match=r"calibration.jsonl: record 1 is not a benchmark trial record"):
        rp.load([folder])
    assert rp.main([str(folder), "--out", str(tmp_path / "out")]) == 2


def test_report_refuses_to_merge_two_versions_of_a_protocol(tmp_path):
    """`bench report a/ b/` once put records of two protocol hashes into one table under the first one's hash."""
    a = _folder(tmp_path, "a", [r for r in HAND if r["method"] == "A"])
    b = _folder(tmp_path, "b", [dict(r, protocol_hash="x" * 16) for r in HAND if r["method"] == "B"])
    c = _folder(tmp_path, "c", [dict(r, version="0.2.0") for r in HAND if r["method"] == "B"])
    assert set(rp.load([a, _folder(tmp_path, "b2", [r for r in HAND if r["method"] == "B"])])) == {"hand"}
    with pytest.raises(rp.ReportError, match=r"hand: the records hold 2 versions of the protocol \(hash hhhh.*hash xxxx"):
        rp.load([a, b])
    with pytest.raises(rp.ReportError, match=r"version 0.2.0\): 5 records"):
        rp.load([a, c])
    assert rp.main([str(a), str(b), "--out", str(tmp_path / "out"), "--no-plots"]) == 2
    assert rp.main([str(a), "--out", str(tmp_path / "out"), "--no-plots"]) == 0


def test_report_wall_times_and_readme_block(tmp_path):
    folder = tmp_path / "hand"
    folder.mkdir()
    (folder / "hand.jsonl").write_text("".join(json.dumps(r) + "\n" for r in HAND))
    runs = [{"protocol": "hand", "methods": ["A"], "ran": 6, "skipped": 0, "wall_s": 90.0, "trials_per_hour": 240.0,
             "workers": 2, "host": "vm", "cpus": 2, "finished_at": "2026-12-14T18:00:00+0000"},
            {"protocol": "hand", "methods": ["B"], "ran": 0, "skipped": 5, "wall_s": 1.0, "trials_per_hour": 0.0,
             "workers": 2, "host": "vm", "cpus": 2, "finished_at": "2026-12-14T18:01:00+0000"}]
    (folder / "hand.runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in runs))
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\n<!-- bench-report:hand -->\nold\n<!-- /bench-report:hand -->\ntail\n")
    assert rp.main([str(folder), "--out", str(tmp_path / "out"), "--no-plots", "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert "\nold\n" not in text and text.endswith("<!-- /bench-report:hand -->\ntail\n")
    assert "| A | 6 | 3 | 0 | 1 | 1 | 1 | 60.0 % |" in text
    assert "| A | 6 | 1.5 min | 2 | 240 | vm, 2 | 2026-12-14T18:00:00+0000 |" in text  # a sitting that ran nothing is left out
    assert "| B | 0 |" not in text
    bare = tmp_path / "bare.md"
    bare.write_text("no markers\n")
    assert rp.main([str(folder), "--out", str(tmp_path / "out2"), "--no-plots", "--readme", str(bare)]) == 2


def test_a_local_ray_instance_runs_its_workers_at_niceness_0(monkeypatch):
    from benchmarks.backends import _local_worker_niceness

    monkeypatch.delenv("RAY_worker_niceness", raising=False)
    with _local_worker_niceness("0"):
        assert os.environ["RAY_worker_niceness"] == "0"
    assert "RAY_worker_niceness" not in os.environ  # only while ray.init starts the local instance
    with _local_worker_niceness(None):  # a cluster address: left alone
        assert "RAY_worker_niceness" not in os.environ
    monkeypatch.setenv("RAY_worker_niceness", "5")
    with _local_worker_niceness("0"):  # the user's setting wins
        assert os.environ["RAY_worker_niceness"] == "5"
    assert os.environ["RAY_worker_niceness"] == "5"


def test_report_of_several_folders_writes_each_protocols_report_beside_its_records(tmp_path):
    """Without --out, each protocol's files go to the report/ folder of the results folder that holds it, not all
    into the first folder's."""
    a = _folder(tmp_path, "a", [r for r in HAND if r["method"] == "A"])
    b = _folder(tmp_path, "b", [dict(r, protocol="other") for r in HAND if r["method"] == "B"])
    assert rp.main([str(a), str(b), "--no-plots"]) == 0
    proto = HAND[0]["protocol"]
    assert (a / "report" / f"{proto}.md").is_file() and (b / "report" / "other.md").is_file()
    assert not (a / "report" / "other.md").exists() and not (b / "report" / f"{proto}.md").exists()
