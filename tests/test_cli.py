"""The ``activegrasp`` console script: subcommands, did-you-mean errors, and a real command end to end."""
from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

from benchmarks import cli


def test_help_lists_every_command(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in [*cli.COMMANDS, *cli.GROUPS]:
        assert name in out
    for subs in cli.GROUPS.values():
        for sub in subs:
            assert sub in out


def test_unknown_commands_suggest_the_close_one(capsys):
    assert cli.main(["bech"]) == 2
    assert "did you mean 'bench'" in capsys.readouterr().err
    assert cli.main(["bench", "reech"]) == 2
    assert "did you mean 'reach'" in capsys.readouterr().err
    assert cli.main([]) == 2


def test_every_command_module_has_a_main():
    import importlib

    modules = [m for m, _, _ in cli.COMMANDS.values()] + [m for subs in cli.GROUPS.values() for m, *_ in subs.values()]
    for m in modules:
        assert callable(importlib.import_module(m).main), m


def test_verify_runs_on_the_real_ycb_copy(ycb_dir, capsys):
    assert cli.main(["verify", "ycb", "--dir", ycb_dir]) == 0
    assert "220 files verified" in capsys.readouterr().out


def test_console_script_is_installed_and_runs_like_python_m(ycb_dir):
    exe = shutil.which("activegrasp") or str(__import__("pathlib").Path(sys.executable).with_name("activegrasp"))
    a = subprocess.run([exe, "verify", "ycb", "--dir", ycb_dir], capture_output=True, text=True, timeout=120)
    b = subprocess.run([sys.executable, "-m", "activegrasp_env.assets", "verify", "ycb", "--dir", ycb_dir],
                       capture_output=True, text=True, timeout=120)
    assert a.returncode == b.returncode == 0, (a.stderr, b.stderr)
    assert a.stdout == b.stdout
