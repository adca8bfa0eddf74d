"""experiments.ebm_eval's table (the paper's Tab. 3 layout) and the merging of per-model result files."""
import json

from experiments.ebm_eval import ebm_eval


def _row(name, **kw):
    r = {"model": name, "AP": 0.5, "ECE": 0.1, "acc_t_cm": 1.0, "acc_r_deg": 20.0, "rec_t_cm": 2.0, "rec_r_deg": 30.0,
         "ece_bullet": float("nan"), "sr_bullet": float("nan"), "trials": 0}
    r.update(kw)
    return r


def test_table_marks_missing_bullet_and_val_columns():
    out = ebm_eval.table([_row("a", val_AP=0.4, val_ECE=0.2), _row("b", ece_bullet=0.12, sr_bullet=0.7, trials=30)])
    lines = out.splitlines()
    assert lines[0].endswith("| S / D / F / I | val AP | val ECE |")
    assert lines[2] == "| a | 0.500 | 0.100 | 1.00 | 20.0 | 2.00 | 30.0 | - | - | - | 0.400 | 0.200 |"
    assert lines[3] == "| b | 0.500 | 0.100 | 1.00 | 20.0 | 2.00 | 30.0 | 0.120 | 0.70 (30) | - | - | - |"


def test_bullet_cells_with_outcomes_and_no_executed_grasp():
    row = _row("c", ece_bullet=0.25, sr_bullet=0.5, trials=4, executed=3,
               outcomes={"success": 2, "drop": 1, "fail": 0, "invalid": 1})
    assert ebm_eval._bullet_cells(row) == "0.250 (3) | 0.50 (4) | 2 / 1 / 0 / 1"
    none = _row("d", ece_bullet=float("nan"), sr_bullet=0.0, trials=4, executed=0,
                outcomes={"success": 0, "drop": 0, "fail": 0, "invalid": 4})
    assert ebm_eval._bullet_cells(none) == "- (0) | 0.00 (4) | 0 / 0 / 0 / 4"


def test_from_json_merges_files_in_order(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps([_row("first"), _row("second")]))
    b.write_text(json.dumps([_row("third", ece_bullet=0.2, sr_bullet=0.5, trials=10)]))
    assert ebm_eval.main(["--from-json", str(b), str(a)]) == 0
    names = [line.split("|")[1].strip() for line in capsys.readouterr().out.splitlines()[2:] if line.startswith("|")]
    assert names == ["third", "first", "second"]
