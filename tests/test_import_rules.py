"""The layering rules, checked over the whole tree (no exceptions):

* ``policies/`` sees observations only: of ``activegrasp_env`` it may import the public, simulator-free API
  (``types``, ``observation``, ``geometry``, ``threads``, ``point_sets``), and it never reaches into an env's simulator (``.world``,
  ``.views``) through ``unwrapped``.
* Only ``activegrasp_env`` imports pybullet (``tests/`` may, to check the physics itself).
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PUBLIC_API = {"activegrasp_env.types", "activegrasp_env.observation", "activegrasp_env.geometry", "activegrasp_env.threads",
              "activegrasp_env.point_sets"}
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
