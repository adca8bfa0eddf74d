"""experiments.calibrate_ebm: the YCB trial plan, the object-held-out check, and one real trial (resumable)."""
import json

import numpy as np
import pytest
import torch

from experiments.calibrate_ebm import calibrate_ebm as cal
from policies.grasping.ebm.calibration import ece, probabilities


def test_object_folds_alternate_sorted_names_and_need_four_objects():
    assert cal.object_folds(["a", "b", "c", "a"]) is None
    folds = cal.object_folds(["d", "a", "c", "b", "a"])
    assert folds.tolist() == [1, 0, 0, 1, 0]  # a, c -> 0; b, d -> 1: every grasp of an object in one fold


def test_held_out_check_recovers_an_overconfident_temperature():
    # logits whose outcomes follow p_S at T = 2, reported at T = 1 (overconfident): the temperature fitted on
    # one half of the objects must fix the other half's calibration
    rng = np.random.default_rng(0)
    logits = torch.tensor(rng.normal([4.0, 0.0], [3.0, 2.0], size=(2000, 2)))
    y = rng.random(2000) < probabilities(logits, 2.0)
    targets = [f"obj{i % 8}" for i in range(2000)]
    lines = cal.held_out_report(logits, y, cal.object_folds(targets), t_old=1.0)
    assert len(lines) == 2
    for line in lines:
        t = float(line.split("= ")[1].split(";")[0])
        assert 1.7 < t < 2.3, line
        before, after = (float(x) for x in line.split("ECE ")[1].split(" -> "))
        assert after < 0.05 < before, line
    assert ece(probabilities(logits, 2.0), y) < 0.05


def test_setting_needs_the_ycb_env(tmp_path):
    with pytest.raises(SystemExit, match="needs the YCB env"):
        cal.main(["--env", "ActiveGrasp-Procedural-v0", "--setting", "isolated", "--trials", "1",
                  "--jsonl", str(tmp_path / "t.jsonl"), "--out", str(tmp_path / "m.pt")])


def test_one_real_isolated_ycb_trial_is_recorded_and_resumed(ycb_dir, tmp_path):
    jsonl, out = tmp_path / "t.jsonl", tmp_path / "m.pt"
    args = ["--model", "assets/models/ebm.pt", "--env", "ActiveGrasp-YCB-v0", "--setting", "isolated", "--seed", "7000",
            "--trials", "1", "--threads", "1", "--jsonl", str(jsonl), "--out", str(out)]
    with pytest.raises(SystemExit, match="too few to fit a temperature"):
        cal.main(args)
    (rec,) = [json.loads(x) for x in jsonl.read_text().splitlines()]
    assert rec["setting"] == "isolated" and rec["env"] == "ActiveGrasp-YCB-v0" and rec["seed"] == 7000
    assert rec["outcome"] in ("success", "drop", "fail", "invalid")
    if rec["executed_index"] >= 0:  # the executed row's raw logits reproduce its reported p_S at T_cal
        from policies.grasping.ebm.policy import load_model

        t_cal = load_model("assets/models/ebm.pt").calibration_temperature
        p = probabilities(torch.tensor([rec["logits"]], dtype=torch.float64), t_cal)[0]
        assert abs(p - rec["p_success"]) < 1e-4
    with pytest.raises(SystemExit, match="too few"):
        cal.main(args)  # resumed: the trial is not run again
    assert len(jsonl.read_text().splitlines()) == 1 and not out.exists()


def test_ranges():
    assert cal._ranges([1, 2, 3, 7, 8, 10]) == "1-3, 7-8, 10" and cal._ranges([]) == ""


def test_fit_only_fits_on_the_records_of_several_files(tmp_path, capsys):
    """Two shards' records (as from two processes side by side): --fit-only runs nothing, fits on all of them
    and writes the temperature and where it came from into the checkpoint."""
    from policies.grasping.ebm.checkpoint import read_checkpoint
    from policies.grasping.ebm.policy import load_model

    rng = np.random.default_rng(1)
    logits = rng.normal([4.0, 0.0], [3.0, 2.0], size=(60, 2))
    y = rng.random(60) < probabilities(torch.tensor(logits), 2.5)
    files = [tmp_path / "a.jsonl", tmp_path / "b.jsonl"]
    for f, seeds in zip(files, (range(7000, 7030), range(7160, 7190))):
        f.write_text("".join(json.dumps({"seed": s, "env": "ActiveGrasp-YCB-v0", "setting": "isolated" if s % 2 == 0 else "clutter",
                                         "target": f"obj{s % 6}", "outcome": "success" if y[i] else "drop", "executed_index": 0,
                                         "logits": logits[i].tolist()}) + "\n"
                             for s, i in zip(seeds, range(len(seeds)) if f.name == "a.jsonl" else range(30, 60))))
    out = tmp_path / "cal.pt"
    assert cal.main(["--model", "assets/models/ebm.pt", "--env", "ActiveGrasp-YCB-v0", "--fit-only",
                     "--jsonl", *map(str, files), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "60 executed grasps of 60 trials" in printed and "object-held-out fold 0" in printed
    t = load_model(out).calibration_temperature
    assert 1.8 < t < 3.5
    src = read_checkpoint(out)["meta"]["calibration_source"]
    assert "seeds 7000-7029, 7160-7189" in src and "clutter + isolated scenes" in src
    with pytest.raises(SystemExit, match="was run in ActiveGrasp-YCB-v0"):
        cal.main(["--model", "assets/models/ebm.pt", "--fit-only", "--jsonl", str(files[0]), "--out", str(out)])
