"""The product from a wheel: built from this checkout, installed into a fresh venv outside it, it runs the demo,
the quick benchmark and loads the shipped grasp model, with every file coming from the installed package.

Only the wheel itself is installed fresh (``--no-deps``); its dependencies (torch, pybullet, ...) come from the
test venv through a path file, so the test takes a minute rather than a full dependency install.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _sh(cmd: list[str], cwd: Path, env: dict | None = None, timeout: int = 600) -> str:
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"{' '.join(map(str, cmd))} -> {p.returncode}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p.stdout + p.stderr


@pytest.mark.slow
def test_wheel_installs_and_runs_outside_the_checkout(tmp_path):
    # a copy of the source tree, so the build leaves nothing in the checkout (setuptools builds in build/)
    src = tmp_path / "src"
    top = {".git", ".venv", "out", "results", "build", "data", "runs", ".pytest_cache", ".cache"}  # at the root only
    anywhere = shutil.ignore_patterns("*.egg-info", "__pycache__")
    shutil.copytree(ROOT, src, ignore=lambda d, names: set(anywhere(d, names)) | (top & set(names) if Path(d) == ROOT else set()))
    wheels = tmp_path / "wheels"
    _sh([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(src)],
        cwd=tmp_path)
    (whl,) = wheels.glob("activegrasp-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    for must in ("activegrasp_assets/models/ebm.pt", "benchmarks/protocols/quick.toml",
                 "benchmarks/protocols/paper100.toml", "activegrasp_env/__init__.py",
                 "benchmarks/site/static/index.html", "benchmarks/site/static/site.js", "benchmarks/site/static/site.css"):
        assert must in names, must
    assert sum(n.startswith("activegrasp_assets/scenes/") and n.endswith(".json") for n in names) >= 100
    assert not any(n.startswith(("tests/", "results/", "experiments/")) for n in names)

    venv = tmp_path / "fresh"
    _sh([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    py = venv / "bin" / "python"
    _sh([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q", str(whl)], cwd=tmp_path)
    site = Path(_sh([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp_path).strip())
    # the dependencies from this venv; its own .pth files (the editable install of the checkout) are not read
    (site / "zz_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["ACTIVEGRASP_CACHE_DIR"] = str(tmp_path / "cache")
    where = _sh([str(py), "-c", "import activegrasp_env, benchmarks, policies, activegrasp_assets as a; "
                 "print(activegrasp_env.__file__, benchmarks.__file__, policies.__file__, a.ASSETS_DIR)"], cwd=work, env=env)
    for path in where.split():
        assert Path(path).resolve().is_relative_to(venv.resolve()), where  # nothing from the checkout
    loaded = _sh([str(py), "-c", "from policies.grasping.registry import make_grasp_policy as m; p = m('ebm-centred'); "
                  "print(type(p).__name__, p.centring is not None)"], cwd=work, env=env)
    assert "EBMGraspPolicy True" in loaded
    cli = venv / "bin" / "activegrasp"
    demo = _sh([str(cli), "demo", "--episodes", "1", "--out", str(work / "demo")], cwd=work, env=env)
    assert (work / "demo" / "views.png").is_file(), demo
    bench = _sh([str(cli), "bench", "run", "--protocol", "quick", "--methods", "random+antipodal", "--limit", "1",
                 "--workers", "0", "--no-progress", "--out", str(work / "res")], cwd=work, env=env)
    assert "ran 1 trials" in bench and (work / "res" / "quick.jsonl").is_file(), bench
