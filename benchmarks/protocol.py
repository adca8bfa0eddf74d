"""Benchmark protocols: TOML files that fix the scenes, targets, trials and env settings of a benchmark run.

``load_protocol("paper400")`` reads ``benchmarks/protocols/paper400.toml`` (a shipped name) or any path to a
``.toml`` file, validates it into a :class:`Protocol` (errors name the field and what is allowed; unknown
keys are errors that list the allowed ones) and :func:`trial_list` expands it into its trials, each with its
scene, target, repetition and seed. The file format, the target rule and the seed rule are described in
``docs/benchmark.md``; in short::

    [protocol]                       # name (required), description, seed
    [scenes]                         # object_set, dir, count | ids, num_objects
    [targets]                        # per_scene, max_min_extent, rule, max_visible_fraction, visibility
    [trials]                         # per_target
    [env]                            # num_initial_views, view_budget, num_candidates, image_size, renderer, max_grasps, view_cost, restore_after_reset, initial_eyes

**Targets** of a scene: the scene file's own target first, then ``per_scene - 1`` more objects of the scene
drawn without replacement by ``numpy.random.default_rng([1, seed, scene_seed])`` among its other objects of
*graspable size* (smallest side of the object's box <= ``max_min_extent``, 0.075 m: the Panda opens 8 cm),
then, if too few are graspable, among the rest (``rule = "seeded"``, the default). With ``rule =
"least-visible"`` the targets are the scene's graspable-size objects that the first fixed initial view sees least:
visible fraction (``benchmarks.target_visibility``, committed as ``<scene dir>/visibility.json``) below
``max_visible_fraction`` (0.8), least visible first, at most ``per_scene``; a scene may give fewer or none. The
figures must be measured from the protocol's first initial view: a protocol that moves it (``[env] initial_eyes``)
names a file measured from its eye (``[targets] visibility``, a file in the scene folder, made by
``python -m benchmarks.target_visibility --eye X Y Z --out ...``); a file measured from another eye is an error.
**Trial order** is repetition-major (every scene and target
once, then again), so a protocol with ``per_target = 1`` is a prefix of the same protocol with more
repetitions. **Seeds**: the trial (scene seed ``s``, target ``t``, repetition ``r``) of a protocol with seed
``p`` has seed ``SeedSequence([2, p, s, t, r]).generate_state(1)[0]``, so it does not depend on which other
scenes a protocol selects; every method gets the same seed on a trial (paired comparisons).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from activegrasp_assets import asset_path
from activegrasp_env.naming import did_you_mean, unknown_keys

ROOT = Path(__file__).resolve().parents[1]
"""The project root of a checkout (an installed package finds the shipped scenes through ``asset_path``)."""
PROTOCOL_DIR = Path(__file__).resolve().parent / "protocols"
"""The shipped protocol files (``<name>.toml``)."""
OBJECT_SETS = ("procedural", "ycb")
RENDERERS = ("tiny", "egl")
ENV_KEYS = ("num_initial_views", "view_budget", "num_candidates", "image_size", "renderer", "max_grasps", "view_cost",
            "restore_after_reset", "initial_eyes")
"""The env settings a protocol may fix (the rest are the env's defaults)."""
TARGET_RULES = ("seeded", "least-visible")
"""The target rules of ``[targets] rule`` (module docstring)."""
TARGET_STREAM, TRIAL_STREAM = 1, 2
"""First words of the seed sequences of the target draw and of the trial seeds (keeps the streams apart)."""


class ProtocolError(ValueError):
    """A protocol file that cannot be used: the message names the field and what is allowed."""


@dataclass(frozen=True)
class Protocol:
    """A validated protocol (see the module docstring for every field's meaning)."""

    name: str
    description: str = ""
    seed: int = 0
    object_set: str = "procedural"
    scene_dir: str = ""
    """The scene folder, resolved to an absolute path."""
    scene_count: int | None = None
    """The first ``scene_count`` scenes of the folder's ``index.json`` (None with ``scene_ids``: all of them)."""
    scene_ids: tuple[int, ...] | None = None
    """Scenes by their seed in ``index.json`` (exclusive with ``scene_count``)."""
    num_objects: int = 10
    targets_per_scene: int = 1
    target_max_min_extent: float = 0.075
    target_rule: str = "seeded"
    """``"seeded"`` (the scene's own target, then seeded draws) or ``"least-visible"`` (module docstring)."""
    target_max_visible: float = 0.8
    """With ``"least-visible"``: only objects whose visible fraction in the first initial view is below this."""
    target_visibility: str = "visibility.json"
    """With ``"least-visible"``: the file of visible fractions in the scene folder, measured from the first initial view."""
    trials_per_target: int = 1
    env: dict = field(default_factory=dict)
    """Env settings (keys of :data:`ENV_KEYS`); object_set and num_objects come from ``[scenes]``."""
    source: str = ""
    """The file it was read from."""

    def env_kwargs(self, **overrides: Any) -> dict:
        """Keyword arguments of ``gym.make`` for this protocol (``overrides`` on top, e.g. a method's view budget)."""
        kw = {"object_set": self.object_set, "num_objects": self.num_objects, **self.env, **overrides}
        if "image_size" in kw and isinstance(kw["image_size"], list):
            kw["image_size"] = tuple(kw["image_size"])
        return kw

    @property
    def view_budget(self) -> int:
        return int(self.env.get("view_budget", 2))

    @property
    def renderer(self) -> str:
        return str(self.env.get("renderer", "tiny"))

    def to_dict(self) -> dict:
        """JSON-safe dict of the settings (the scene folder as given in the file is not kept: it is resolved)."""
        d = dataclasses.asdict(self)
        d["scene_ids"] = None if self.scene_ids is None else list(self.scene_ids)
        if self.target_rule == "seeded":  # not written for the default rule: the older protocols keep their hashes
            del d["target_rule"], d["target_max_visible"]
        if self.target_visibility == "visibility.json":  # nor the default file
            d.pop("target_visibility", None)
        return d


@dataclass(frozen=True)
class Trial:
    """One trial of a protocol: a scene file, a target object in it, a repetition and the seed."""

    index: int
    """Position in the protocol's trial list (the ``trial`` of a record)."""
    scene: str
    """The scene file's stem, e.g. ``"0012"``."""
    scene_file: str
    scene_seed: int
    target: int
    """Index of the target in the scene's objects (the env's ``target`` reset option)."""
    target_name: str
    repeat: int
    seed: int

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# ------------------------------------------------------------------------------------------------------ loading
_SCHEMA: dict[str, tuple[str, ...]] = {
    "protocol": ("name", "description", "seed"),
    "scenes": ("object_set", "dir", "count", "ids", "num_objects"),
    "targets": ("per_scene", "max_min_extent", "rule", "max_visible_fraction", "visibility"),
    "trials": ("per_target",),
    "env": ENV_KEYS,
}


def shipped_protocols() -> list[str]:
    """Names of the protocol files shipped in ``benchmarks/protocols/``."""
    return sorted(p.stem for p in PROTOCOL_DIR.glob("*.toml"))


def protocol_path(name_or_path: str | os.PathLike) -> Path:
    """The file of a shipped protocol name (``"quick"``) or of a path; ProtocolError naming the choices if neither."""
    s = str(name_or_path)
    p = Path(s).expanduser()
    if p.suffix == ".toml" or os.sep in s or "/" in s:
        if not p.is_file():
            raise ProtocolError(f"protocol file {p} does not exist (shipped protocols: {shipped_protocols()})")
        return p
    if (PROTOCOL_DIR / f"{s}.toml").is_file():
        return PROTOCOL_DIR / f"{s}.toml"
    if p.is_file():
        return p
    names = shipped_protocols()
    raise ProtocolError(f"unknown protocol {s!r}{did_you_mean(s, names)}; shipped protocols: {names}, or the path of a .toml file")


def load_protocol(name_or_path: str | os.PathLike | Protocol) -> Protocol:
    """Read and validate a protocol file (a shipped name or a path)."""
    if isinstance(name_or_path, Protocol):
        return name_or_path
    path = protocol_path(name_or_path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ProtocolError(f"{path}: not valid TOML: {e}") from e
    try:
        return parse_protocol(data, base_dir=path.parent, source=str(path))
    except ProtocolError as e:
        raise ProtocolError(f"{path}: {e}") from None


def parse_protocol(data: dict, base_dir: str | os.PathLike | None = None, source: str = "") -> Protocol:
    """Validate a parsed protocol (the dict ``tomllib`` gives) into a :class:`Protocol`."""
    if not isinstance(data, dict):
        raise ProtocolError(f"a protocol is a table of sections {list(_SCHEMA)}, got {type(data).__name__}")
    _unknown_keys("the protocol's top level", data, tuple(_SCHEMA))
    sections = {}
    for sec, keys in _SCHEMA.items():
        val = data.get(sec, {})
        if not isinstance(val, dict):
            raise ProtocolError(f"[{sec}] must be a table with keys {list(keys)}, got {val!r}")
        _unknown_keys(f"[{sec}]", val, keys)
        sections[sec] = val
    p, s, t, r, e = (sections[k] for k in ("protocol", "scenes", "targets", "trials", "env"))

    if "name" not in p:
        raise ProtocolError("protocol.name is required: a short identifier, e.g. name = \"my_protocol\"")
    name = _string("protocol.name", p["name"])
    if not name or not all(c.isalnum() or c in "-_." for c in name):
        raise ProtocolError(f"protocol.name must be non-empty letters, digits, '-', '_' or '.', got {name!r} "
                            "(it names the results file <name>.jsonl)")
    description = _string("protocol.description", p.get("description", ""))
    seed = _integer("protocol.seed", p.get("seed", 0), 0, 2**32 - 1)

    object_set = _choice("scenes.object_set", s.get("object_set", "procedural"), OBJECT_SETS)
    scene_dir = _scene_dir(s.get("dir", f"assets/scenes/{object_set}"), base_dir)
    if "count" in s and "ids" in s:
        raise ProtocolError("scenes.count and scenes.ids exclude each other: give the first N scenes (count) or "
                            "scenes by seed (ids)")
    count = _integer("scenes.count", s["count"], 1) if "count" in s else None
    ids = None
    if "ids" in s:
        if not isinstance(s["ids"], list) or not s["ids"]:
            raise ProtocolError(f"scenes.ids must be a non-empty list of scene seeds, got {s['ids']!r}")
        ids = tuple(_integer(f"scenes.ids[{i}]", v, 0) for i, v in enumerate(s["ids"]))
        if len(set(ids)) != len(ids):
            raise ProtocolError(f"scenes.ids must not repeat a scene, got {list(ids)}")
    num_objects = _integer("scenes.num_objects", s.get("num_objects", 10), 1)

    per_scene = _integer("targets.per_scene", t.get("per_scene", 1), 1, num_objects)
    max_extent = _number("targets.max_min_extent", t.get("max_min_extent", 0.075), 0.0)
    rule = _choice("targets.rule", t.get("rule", "seeded"), TARGET_RULES)
    if "max_visible_fraction" in t and rule != "least-visible":
        raise ProtocolError("targets.max_visible_fraction belongs to rule = \"least-visible\"")
    max_visible = _number("targets.max_visible_fraction", t.get("max_visible_fraction", 0.8), 0.0)
    if max_visible > 1.0:
        raise ProtocolError(f"targets.max_visible_fraction must be in [0, 1], got {max_visible}")
    if "visibility" in t and rule != "least-visible":
        raise ProtocolError("targets.visibility belongs to rule = \"least-visible\"")
    visibility = _string("targets.visibility", t.get("visibility", "visibility.json"))
    if not visibility.endswith(".json") or Path(visibility).name != visibility:
        raise ProtocolError(f"targets.visibility must be the name of a .json file in the scene folder, got {visibility!r}")
    per_target = _integer("trials.per_target", r.get("per_target", 1), 1)

    env = dict(e)
    if "renderer" in env:
        _choice("env.renderer", env["renderer"], RENDERERS)
    try:  # the env's own validation, which names the field and its allowed values
        from activegrasp_env.env_config import EnvConfig

        EnvConfig.merge(object_set=object_set, num_objects=num_objects,
                        **{k: tuple(v) if isinstance(v, list) else v for k, v in env.items()})
    except ValueError as err:
        raise ProtocolError(f"[env]: {err}") from None
    proto = Protocol(name=name, description=description, seed=seed, object_set=object_set, scene_dir=str(scene_dir),
                     scene_count=count, scene_ids=ids, num_objects=num_objects, targets_per_scene=per_scene,
                     target_max_min_extent=max_extent, target_rule=rule, target_max_visible=max_visible,
                     target_visibility=visibility, trials_per_target=per_target, env=env, source=source)
    scene_entries(proto)  # the scenes must exist now, not when a worker starts
    return proto


def _unknown_keys(where: str, table: dict, allowed: tuple[str, ...]) -> None:
    bad = [k for k in table if k not in allowed]
    if bad:
        raise ProtocolError(f"unknown key(s) {unknown_keys(bad, allowed)} in {where}; allowed keys: {list(allowed)}")


def _string(name: str, v: Any) -> str:
    if not isinstance(v, str):
        raise ProtocolError(f"{name} must be a string, got {v!r}")
    return v


def _integer(name: str, v: Any, low: int, high: int | None = None) -> int:
    allowed = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"
    if isinstance(v, bool) or not isinstance(v, int):
        raise ProtocolError(f"{name} must be {allowed}, got {v!r} ({type(v).__name__})")
    if v < low or (high is not None and v > high):
        raise ProtocolError(f"{name} must be {allowed}, got {v}")
    return v


def _number(name: str, v: Any, low: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= low:
        raise ProtocolError(f"{name} must be a finite number > {low}, got {v!r}")
    return float(v)


def _choice(name: str, v: Any, allowed: tuple[str, ...]) -> str:
    if v not in allowed:
        raise ProtocolError(f"{name} must be one of {list(allowed)}, got {v!r}{did_you_mean(str(v), allowed)}")
    return v


def _scene_dir(value: Any, base_dir: str | os.PathLike | None) -> Path:
    """A relative folder is looked up next to the protocol file, then (``assets/...``) in the shipped files,
    then in the project root of a checkout."""
    d = Path(_string("scenes.dir", value)).expanduser()
    tried = [d] if d.is_absolute() else [Path(base_dir) / d] if base_dir is not None else []
    if not d.is_absolute():
        if len(d.parts) > 1 and d.parts[0] == "assets":
            tried.append(asset_path(*d.parts[1:]))
        tried.append(ROOT / d)
    for c in tried:
        if (c / "index.json").is_file():
            return c.resolve()
    raise ProtocolError(f"scenes.dir {value!r}: no scene folder with an index.json at {[str(c) for c in tried]} "
                        "(make one with: python -m benchmarks.make_scenes --out DIR)")


# --------------------------------------------------------------------------------------------------- trial list
def scene_entries(proto: Protocol) -> list[dict]:
    """The protocol's entries of the scene folder's ``index.json`` (file, seed, target), in protocol order."""
    root = Path(proto.scene_dir)
    index = json.loads((root / "index.json").read_text())
    if index.get("object_set") != proto.object_set:
        raise ProtocolError(f"scenes.dir {root} holds {index.get('object_set')!r} scenes but scenes.object_set is "
                            f"{proto.object_set!r}")
    entries = list(index["scenes"])
    if proto.scene_ids is not None:
        by_seed = {e["seed"]: e for e in entries}
        missing = [i for i in proto.scene_ids if i not in by_seed]
        if missing:
            raise ProtocolError(f"scenes.ids {missing} are not in {root / 'index.json'}; available: {sorted(by_seed)}")
        entries = [by_seed[i] for i in proto.scene_ids]
    elif proto.scene_count is not None:
        if proto.scene_count > len(entries):
            raise ProtocolError(f"scenes.count = {proto.scene_count} but {root} has only {len(entries)} scenes "
                                "(add more with: python -m benchmarks.make_scenes --append ...)")
        entries = entries[: proto.scene_count]
    return entries


def object_extents(object_set: str) -> Callable[[str], tuple[float, float, float]]:
    """name -> the object's box size (m), from the object set (YCB: ``$ACTIVEGRASP_YCB_DIR`` and its cache)."""
    from activegrasp_env.objects import get_object_set

    objects = get_object_set(object_set)
    return lambda name: tuple(objects.spec(name).extents or (math.inf,) * 3)


def choose_targets(scene, per_scene: int, seed: int, max_min_extent: float,
                   extents: Callable[[str], tuple[float, float, float]]) -> list[int]:
    """The target indices of one scene (the rule of the module docstring)."""
    own = int(scene.target)
    others = [i for i in range(len(scene.objects)) if i != own]

    def smallest_side(i: int) -> float:
        return min(extents(scene.objects[i].name))

    small = [i for i in others if smallest_side(i) <= max_min_extent]
    large = [i for i in others if i not in small]
    rng = np.random.default_rng([TARGET_STREAM, seed, int(scene.seed if scene.seed is not None else -1) & 0xFFFFFFFF])
    picked = [int(small[j]) for j in rng.permutation(len(small))]
    picked += [int(large[j]) for j in rng.permutation(len(large))]
    return [own] + picked[: per_scene - 1]


def least_visible_targets(scene, fractions: list[float], per_scene: int, max_visible: float, max_min_extent: float,
                          extents: Callable[[str], tuple[float, float, float]]) -> list[int]:
    """The ``least-visible`` targets of one scene: its graspable-size objects whose visible fraction in the first
    initial view is below ``max_visible`` (and known), least visible first (ties: scene order), at most
    ``per_scene``. A scene may give none."""
    if len(fractions) != len(scene.objects):
        raise ProtocolError(f"the visibility figures have {len(fractions)} objects, the scene {len(scene.objects)}: "
                            "remeasure them (python -m benchmarks.target_visibility)")
    ok = [i for i, f in enumerate(fractions)
          if math.isfinite(f) and f < max_visible and min(extents(scene.objects[i].name)) <= max_min_extent]
    return sorted(ok, key=lambda i: (fractions[i], i))[:per_scene]


def first_initial_eye(proto: Protocol) -> tuple[float, float, float]:
    """The camera position of the protocol's first fixed initial view (``[env] initial_eyes`` or the paper's)."""
    eyes = proto.env.get("initial_eyes")
    if eyes:
        return tuple(float(v) for v in eyes[0])
    from activegrasp_env.protocol import ProtocolConfig

    return tuple(float(v) for v in ProtocolConfig().initial_eyes[0])


def trial_seed(protocol_seed: int, scene_seed: int, target: int, repeat: int) -> int:
    """The seed of one trial (env reset, view selector, grasp policy)."""
    ss = np.random.SeedSequence([TRIAL_STREAM, protocol_seed, scene_seed & 0xFFFFFFFF, target, repeat])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def trial_list(proto: Protocol, extents: Callable[[str], tuple[float, float, float]] | None = None) -> list[Trial]:
    """Every trial of the protocol, in order (repetition-major). ``extents`` defaults to the object set's."""
    from activegrasp_env.scene import Scene

    scenes = []
    for e in scene_entries(proto):
        path = Path(proto.scene_dir) / e["file"]
        scene = Scene.load(path)
        if scene.object_set != proto.object_set or len(scene.objects) != proto.num_objects:
            raise ProtocolError(f"{path} is a {scene.object_set!r} scene of {len(scene.objects)} objects; the protocol "
                                f"asks for {proto.object_set!r} scenes of scenes.num_objects = {proto.num_objects}")
        scenes.append((path, scene))
    if (proto.targets_per_scene > 1 or proto.target_rule == "least-visible") and extents is None:
        extents = object_extents(proto.object_set)
    if proto.target_rule == "least-visible":
        from .target_visibility import load_visibility

        vis_file = Path(proto.scene_dir) / proto.target_visibility
        try:
            vis = load_visibility(proto.scene_dir, proto.target_visibility, eye=first_initial_eye(proto))
        except ValueError as err:
            raise ProtocolError(str(err)) from None
        missing = [path.stem for path, _ in scenes if path.stem not in vis]
        if missing:
            raise ProtocolError(f"{vis_file} has no figures for scenes {missing}: "
                                f"rerun `python -m benchmarks.target_visibility --scenes {proto.scene_dir}`")
        per_scene = [(path, scene, least_visible_targets(scene, vis[path.stem], proto.targets_per_scene,
                                                         proto.target_max_visible, proto.target_max_min_extent, extents))
                     for path, scene in scenes]
    else:
        per_scene = [(path, scene, choose_targets(scene, proto.targets_per_scene, proto.seed, proto.target_max_min_extent,
                                                  extents) if proto.targets_per_scene > 1 else [int(scene.target)])
                     for path, scene in scenes]
    trials = []
    for rep in range(proto.trials_per_target):
        for path, scene, targets in per_scene:
            sseed = int(scene.seed) if scene.seed is not None else int(path.stem)
            for t in targets:
                trials.append(Trial(index=len(trials), scene=path.stem, scene_file=str(path), scene_seed=sseed, target=t,
                                    target_name=scene.objects[t].name, repeat=rep, seed=trial_seed(proto.seed, sseed, t, rep)))
    return trials


def protocol_hash(proto: Protocol, trials: list[Trial]) -> str:
    """A short fingerprint of what a run of the protocol does: its settings (not its name, description or
    folder) and every trial (scene file contents, target, repetition, seed). Runs with different hashes are
    never mixed in one results file or leaderboard."""
    settings = {k: v for k, v in proto.to_dict().items() if k not in ("name", "description", "scene_dir", "source")}
    digests: dict[str, str] = {}
    rows = []
    for t in trials:
        if t.scene_file not in digests:
            digests[t.scene_file] = hashlib.sha256(Path(t.scene_file).read_bytes()).hexdigest()
        rows.append([t.scene, digests[t.scene_file], t.target, t.target_name, t.repeat, t.seed])
    blob = json.dumps({"settings": settings, "trials": rows}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


TRIAL_SETTINGS = ("object_set", "num_objects", "env")
"""The protocol settings a single trial's run depends on (the rest decide *which* trials there are)."""


def trial_hashes(proto: Protocol, trials: list[Trial]) -> list[str]:
    """A fingerprint per trial of what running it does: the env settings, the scene file's contents, the target
    and the seed (not the protocol's name, repetition count or the trial's position). Two protocols that share a
    trial, e.g. paper100 and paper400's first repetition, give it the same fingerprint, so the runner can take its
    record from the other protocol's results (``bench run --reuse``) instead of running it again."""
    settings = {k: v for k, v in proto.to_dict().items() if k in TRIAL_SETTINGS}
    digests: dict[str, str] = {}
    out = []
    for t in trials:
        if t.scene_file not in digests:
            digests[t.scene_file] = hashlib.sha256(Path(t.scene_file).read_bytes()).hexdigest()
        blob = json.dumps({"settings": settings, "scene": digests[t.scene_file], "target": t.target,
                           "target_name": t.target_name, "seed": t.seed}, sort_keys=True, separators=(",", ":"))
        out.append(hashlib.sha256(blob.encode()).hexdigest()[:16])
    return out
