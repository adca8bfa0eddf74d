"""The layering rules, checked over the whole tree (no exceptions):

* ``policies/`` sees observations only: of ``activegrasp_env`` it may import the public, simulator-free API
  (``activegrasp_env.SIMULATOR_FREE_MODULES``), and it never reaches into an env's simulator (``.world``,
  ``.views``) through ``unwrapped``.
* Only ``activegrasp_env`` imports pybullet (``tests/`` may, to check the physics itself).
* Only ``world.py`` reads a world's private members: World's helper modules take their world as a Protocol of
  ``activegrasp_env.world_api`` that declares exactly what each uses, and never import ``world.py``.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import activegrasp_env

ROOT = Path(__file__).resolve().parents[1]
PUBLIC_API = {f"activegrasp_env.{m}" for m in activegrasp_env.SIMULATOR_FREE_MODULES}
"""What policies may import of activegrasp_env: the package's own declaration of its simulator-free API."""
SIMULATOR_ATTRIBUTES = {"world", "_world"}
"""Never read by a policy, on anything."""
ENV_INTERNALS = {"views", "_views", "_obs", "_candidate_q"}
"""Never read by a policy from an env (``env.unwrapped.views`` etc.)."""


def _sources(*dirs: str) -> list[Path]:
    files = [f for d in dirs for f in sorted((ROOT / d).rglob("*.py"))]
    assert files, dirs
    return files


def _imports(tree: ast.AST) -> list[str]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            mod = node.module or ""
            out += [f"{mod}.{a.name}" if mod == "activegrasp_env" else mod for a in node.names]
    return out


def test_policies_see_observations_only():
    bad = []
    for f in _sources("policies"):
        tree = ast.parse(f.read_text())
        for name in _imports(tree):
            if name.split(".")[0] == "activegrasp_env" and name not in PUBLIC_API:
                bad.append(f"{f.relative_to(ROOT)} imports {name}")
            if name.split(".")[0] == "pybullet":
                bad.append(f"{f.relative_to(ROOT)} imports {name}")
        for node in ast.walk(tree):
            if not isinstance(node, ast.Attribute):
                continue
            on_env = not (isinstance(node.value, ast.Name) and node.value.id == "self")
            if node.attr in SIMULATOR_ATTRIBUTES or (on_env and node.attr in ENV_INTERNALS):
                bad.append(f"{f.relative_to(ROOT)}:{node.lineno} reads {ast.unparse(node)} (simulator internals)")
    assert not bad, "\n".join(bad)


def test_only_activegrasp_env_imports_pybullet():
    outside = [d.name for d in ROOT.iterdir() if d.is_dir() and (d / "__init__.py").exists() and d.name != "activegrasp_env"]
    assert {"policies", "benchmarks"} <= set(outside)
    bad = [
        f"{f.relative_to(ROOT)} imports {name}"
        for f in _sources(*outside)
        for name in _imports(ast.parse(f.read_text()))
        if name.split(".")[0] in ("pybullet", "pybullet_data", "pybullet_envs")
    ]
    assert not bad, "\n".join(bad)


def test_importing_every_policy_module_loads_no_simulator():
    mods = sorted(
        ".".join(f.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__") for f in _sources("policies")
    )
    code = (
        "import importlib, sys\n"
        f"for m in {mods!r}: importlib.import_module(m)\n"
        "loaded = [m for m in sys.modules if m.startswith('pybullet') or m in ('activegrasp_env.world', 'activegrasp_env.env')]\n"
        "assert not loaded, loaded\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=300)


def test_the_package_never_imports_the_lab_notebook():
    """``experiments/`` (studies) and ``tests/`` are not installed: nothing installed may import them."""
    bad = [
        f"{f.relative_to(ROOT)} imports {name}"
        for f in _sources("activegrasp_env", "policies", "benchmarks", "assets")
        for name in _imports(ast.parse(f.read_text()))
        if name.split(".")[0] in ("experiments", "tests")
    ]
    assert not bad, "\n".join(bad)
    setup = (ROOT / "setup.py").read_text()
    assert "experiments" not in setup and "tests" not in setup, "setup.py must not package experiments/ or tests/"


def test_every_benchmark_module_is_listed_in_the_package_map():
    """``benchmarks/__init__.py`` lists every module of the benchmark and its speed scripts, one line each: a
    newcomer reads the map, and a study that lands in benchmarks/ by mistake fails here."""
    import benchmarks

    listed = benchmarks.__doc__
    missing = [str(f.relative_to(ROOT)) for f in _sources("benchmarks")
               if f.name != "__init__.py" and f"``{f.relative_to(ROOT / 'benchmarks').with_suffix('').as_posix()}``" not in listed]
    assert not missing, f"not in the map of benchmarks/__init__.py: {missing}"


def test_the_simulator_free_api_loads_no_simulator():
    """Every module ``activegrasp_env.SIMULATOR_FREE_MODULES`` declares imports without pybullet or the world."""
    mods = [f"activegrasp_env.{m}" for m in activegrasp_env.SIMULATOR_FREE_MODULES]
    code = (
        "import importlib, sys\n"
        f"for m in {mods!r}: importlib.import_module(m)\n"
        "loaded = [m for m in sys.modules if m.startswith('pybullet') or m in ('activegrasp_env.world', 'activegrasp_env.env')]\n"
        "assert not loaded, loaded\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=300)


WORLD_HELPERS = {"activegrasp_env.grasp_execution": "GraspingWorld", "activegrasp_env.view_planning": "ViewPlanningWorld",
                 "activegrasp_env.snapshots": "SnapshotWorld", "activegrasp_env.scene_generation": "SceneBuildingWorld",
                 "activegrasp_env.grasp_data.labelling": "LabellingWorld",
                 "activegrasp_env.grasp_data.scene_record": "RecordingWorld"}
"""World's helper modules and the Protocol of ``activegrasp_env.world_api`` each takes its world as."""


def test_only_world_py_reads_a_worlds_private_members():
    bad = []
    for f in _sources("activegrasp_env"):
        if f.relative_to(ROOT).as_posix() == "activegrasp_env/world.py":
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and isinstance(node.value, (ast.Name, ast.Attribute))
                    and (node.value.id if isinstance(node.value, ast.Name) else node.value.attr) in ("world", "w", "_world")):
                bad.append(f"{f.relative_to(ROOT)}:{node.lineno} reads {ast.unparse(node)}")
    assert not bad, "\n".join(bad)


def test_world_helpers_do_not_import_world_py():
    code = (
        "import importlib, sys\n"
        f"for m in {sorted(WORLD_HELPERS)!r}: importlib.import_module(m)\n"
        "assert 'activegrasp_env.world' not in sys.modules, sorted(m for m in sys.modules if m.startswith('activegrasp_env'))\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=300)


def test_each_world_helper_uses_exactly_what_its_protocol_declares():
    from activegrasp_env import world_api

    from conftest import protocol_members

    for mod, proto in WORLD_HELPERS.items():
        f = ROOT / (mod.replace(".", "/") + ".py")
        used = set()
        for node in ast.walk(ast.parse(f.read_text())):
            v = node.value if isinstance(node, ast.Attribute) else None
            if (isinstance(v, ast.Name) and v.id in ("world", "w")) or (
                    isinstance(v, ast.Attribute) and v.attr == "world" and isinstance(v.value, ast.Name) and v.value.id == "self"):
                used.add(node.attr)
        declared = protocol_members(getattr(world_api, proto))
        assert used <= declared, f"{mod} uses {sorted(used - declared)} of the world, which {proto} does not declare"
        inherited = set().union(*(protocol_members(b) for b in getattr(world_api, proto).__bases__ if b.__module__ == world_api.__name__))
        assert declared - inherited <= used, f"{proto} declares {sorted(declared - inherited - used)}, which {mod} never uses"
