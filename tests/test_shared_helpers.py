"""The small helpers with one home each: did-you-mean hints, atomic writes, env ids, the shipped RL agent's
name, and the CLI's moved commands."""
from __future__ import annotations

import warnings

import pytest

from activegrasp_env.files import atomic_path, atomic_write_text
from activegrasp_env.ids import ENV_IDS, env_id_for, object_set_of
from activegrasp_env.naming import did_you_mean, unknown_keys


def test_did_you_mean():
    assert did_you_mean("paper40", ["paper100", "paper400", "quick"]) == " (did you mean 'paper400'?)"
    assert did_you_mean("zzz", ["paper100"]) == ""
    assert did_you_mean("RANDM", ["random", "randoms"], n=2, cutoff=0.5, fold_case=True) == \
        " (did you mean 'random' or 'randoms'?)"
    assert unknown_keys(["sede", "zz", "seed"], ["seed", "name"]) == "'sede' (did you mean 'seed'?), 'zz'"


def test_an_atomic_write_that_fails_leaves_the_old_file_and_no_temporary(tmp_path):
    f = tmp_path / "a.json"
    atomic_write_text(f, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(f) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert f.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    atomic_write_text(tmp_path / "new" / "b.txt", "x")  # makes the folder
    assert (tmp_path / "new" / "b.txt").read_text() == "x"


def test_env_ids_have_one_home():
    import gymnasium as gym

    import activegrasp_env  # noqa: F401  (registers)

    for object_set, env_id in ENV_IDS.items():
        assert env_id_for(object_set) == env_id and object_set_of(env_id) == object_set
        assert gym.spec(env_id).kwargs["object_set"] == object_set
    assert object_set_of("policies.rl:ActiveGrasp-ViewSelection-YCB-v0") == "ycb"
    with pytest.raises(ValueError, match=r"object_set must be one of \['procedural', 'ycb'\], got 'ycbb' \(did you mean 'ycb'\?\)"):
        env_id_for("ycbb")


def test_the_shipped_rl_agent_by_name_and_by_its_old_path():
    from policies.views.rl import agent_paths

    zip_path, meta = agent_paths("rl_main")
    assert zip_path.name == "agent.zip" and zip_path.parent.name == "rl_main" and meta.is_file()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert agent_paths("results/rl_main") == (zip_path, meta)
    assert any(issubclass(w.category, DeprecationWarning) and "rl:rl_main" in str(w.message) for w in caught)
    with pytest.raises(FileNotFoundError, match="no/such/run not found .*holding agent.zip and agent.json"):
        agent_paths("no/such/run")


def test_moved_commands_still_run_from_a_checkout_with_a_warning(capsys):
    from benchmarks import cli

    assert cli.main(["bench", "ebm", "--help"]) == 0
    assert "deprecated" in capsys.readouterr().err
