"""The code blocks of the README and docs/*.md run as written, each alone in a fresh process and an empty folder
(a block may not lean on names an earlier block defined): the Python blocks with the venv's Python, the shell
blocks with ``bash -e`` and the venv's console scripts on the PATH. A block right after a line
``<!-- doc-example: <why>, not run -->`` is skipped: an outline of an interface, an example that needs a generated
dataset, or a long job (hours of training or benchmark) that the line says is checked by hand."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ("README.md", *sorted(f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md")))


def _blocks(doc: str, lang: str = "python") -> list[tuple[str, int, str]]:
    text = (ROOT / doc).read_text()
    out = []
    for m in re.finditer(rf"^```{lang}\n(.*?)^```$", text, flags=re.S | re.M):
        before = text[: m.start()].rstrip().rsplit("\n", 1)[-1]
        if before.startswith("<!-- doc-example:") and before.endswith("not run -->"):
            continue  # an outline of an interface, or an example that needs data, marked as such where it stands
        out.append((doc, text[: m.start()].count("\n") + 1, m.group(1)))
    return out


BLOCKS = [b for doc in DOCS for b in _blocks(doc)]
SHELL_BLOCKS = [b for doc in DOCS for lang in ("bash", "sh", "shell", "console") for b in _blocks(doc, lang)]


def test_the_docs_have_the_examples_this_test_runs():
    # the README: the env, a grasp policy and a view selector of your own; the rest live in docs/*.md
    assert len([b for b in BLOCKS if b[0] == "README.md"]) >= 3 and len(BLOCKS) >= 10


@pytest.mark.slow
@pytest.mark.parametrize("doc,line,code", BLOCKS, ids=[f"{d}:{n}" for d, n, _ in BLOCKS])
def test_a_doc_example_runs_alone(doc, line, code, tmp_path, request):
    if "ActiveGrasp-YCB" in code or 'object_set="ycb"' in code:
        request.getfixturevalue("ycb_dir")  # skips without the YCB files
    script = tmp_path / ("my_views.py" if "my_views:" in code else "example.py")
    script.write_text(code)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, script.name], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"{doc}:{line} failed\n{code}\n--- stderr ---\n{p.stderr[-3000:]}"


def test_the_docs_have_the_shell_examples_this_test_runs():
    # the quick protocol and its report (docs/benchmark.md); the long jobs are marked where they stand
    assert any("--protocol quick" in code for _, _, code in SHELL_BLOCKS)


@pytest.mark.slow
@pytest.mark.parametrize("doc,line,code", SHELL_BLOCKS, ids=[f"{d}:{n}" for d, n, _ in SHELL_BLOCKS])
def test_a_shell_example_runs_alone(doc, line, code, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT),
           "PATH": os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])}
    p = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", code], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=900)
    assert p.returncode == 0, f"{doc}:{line} failed\n{code}\n--- stderr ---\n{p.stderr[-3000:]}"
