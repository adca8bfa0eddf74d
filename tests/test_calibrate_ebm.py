"""benchmarks.calibrate_ebm: the YCB trial plan, the object-held-out check, and one real trial (resumable)."""
import json

import numpy as np
import pytest
import torch

from benchmarks import calibrate_ebm as cal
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
