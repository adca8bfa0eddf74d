"""experiments.grasp_compare: policy specs (with Langevin schedules) and the tables it prints from a JSONL."""
import json

import pytest

from experiments.grasp_compare import grasp_compare as gc


def test_schedule_spec_parses_and_rejects_bad_text():
    cfg = gc.parse_schedule("12x2+4")
    assert (cfg.levels, cfg.steps_per_level, cfg.refine_steps, cfg.num_grasps) == (12, 2, 4, 512)
    for bad in ("12x2", "0x2+1", "ax2+1", "12x0+3"):
        with pytest.raises(ValueError, match="LEVELSxSTEPS\\+REFINE"):
            gc.parse_schedule(bad)


def test_policy_specs():
    name, pol = gc.make_policy("ebm@8x2+3")
    assert name == "ebm@8x2+3" and pol.sampler.levels == 8 and pol.sampler.refine_steps == 3
    assert gc.make_policy("antipodal")[0] == "antipodal"
    with pytest.raises(ValueError, match=r"unknown policy 'antipodal@8x2\+3'"):
        gc.make_policy("antipodal@8x2+3")  # a schedule is for EBM policies only
    with pytest.raises(ValueError, match="unknown policy"):
        gc.make_policy("ebn")
    name, pol = gc.make_policy("ebm@8x2+3^0.4")
    assert name == "ebm@8x2+3^0.4" and pol.sampler.levels == 8 and float(pol.model.temperature) == pytest.approx(0.4)
    with pytest.raises(ValueError, match="energy temperature"):
        gc.make_policy("ebm^warm")
    with pytest.raises(ValueError, match="energy_temperature must be a finite number > 0"):
        gc.make_policy("ebm^0")
    name, pol = gc.make_policy("ebm@8x2+3,centre")
    assert name == "ebm@8x2+3,centre" and pol.centring is not None and pol.sampler.levels == 8
    assert gc.make_policy("ebm")[1].centring is None
    with pytest.raises(ValueError, match="the options after ',' are centre, centre-keep, centre-xy"):
        gc.make_policy("ebm,center")
    with pytest.raises(ValueError, match="unknown policy"):
        gc.make_policy("antipodal,centre")


def test_tables_from_jsonl(tmp_path, capsys):
    recs = [{"setting": "isolated", "trial": f"t{i}", "seed": i, "target": "apple", "policy": "ebm",
             "outcome": "success" if i < 3 else "drop", "reason": "", "executed_index": 0, "p_success": 0.75,
             "decision_s": 1.0, "trial_s": 2.0} for i in range(4)]
    f = tmp_path / "r.jsonl"
    f.write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert gc.main(["--from-jsonl", str(f)]) in (0, None)
    out = capsys.readouterr().out
    # 3 of 4 succeed at p_S 0.75 everywhere: SR 0.75 and a perfectly calibrated single bin (ECE 0)
    assert "| ebm | 3 | 1 | 0 | 0 | 0.75" in out and "0.000 (4)" in out


class _FakeEnv:  # just what isolated_objects reads: env.unwrapped.world.objects.names()
    def __init__(self, names):
        objects = type("O", (), {"names": lambda self: list(names)})()
        self.unwrapped = type("U", (), {"world": type("W", (), {"objects": objects})()})()


def test_isolated_objects_all_or_a_datasets_held_out_objects(tmp_path):
    env = _FakeEnv(["procedural/002", "primitives/box_01", "procedural/001"])
    assert gc.isolated_objects(env, "all") == ["primitives/box_01", "procedural/001", "procedural/002"]
    (tmp_path / "manifest.json").write_text(json.dumps({"split": {"val_objects": ["procedural/002", "ycb/apple", "primitives/box_01"]}}))
    assert gc.isolated_objects(env, f"val:{tmp_path}") == ["procedural/002", "primitives/box_01"]  # manifest order, env's only
    with pytest.raises(ValueError, match="expected 'all' or 'val:DATASET_DIR'"):
        gc.isolated_objects(env, "held-out")
    with pytest.raises(FileNotFoundError, match="manifest.json does not exist"):
        gc.isolated_objects(env, f"val:{tmp_path / 'nowhere'}")
    with pytest.raises(ValueError, match="none of the 3 held-out objects"):
        gc.isolated_objects(_FakeEnv(["ycb/banana"]), f"val:{tmp_path}")
