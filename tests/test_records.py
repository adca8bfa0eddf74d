"""benchmarks.records, the one owner of the results format: the torn-line rule, errors that name the line,
latest-per-trial, the results file's repair and lock, the sittings log."""
from __future__ import annotations

import json

import pytest

from benchmarks.records import (RecordsError, ResultsFile, ResultsLocked, SittingLog, latest_records, read_jsonl,
                                read_results, read_sittings, results_files)


def _line(**kw) -> str:
    return json.dumps({"method": "m", "trial": 0, **kw}) + "\n"


def test_a_torn_last_line_is_left_out_everywhere(tmp_path):
    f = tmp_path / "quick.jsonl"
    f.write_text(_line(outcome="success") + _line(trial=1, outcome="drop") + '{"method": "m", "tri')
    assert [r["trial"] for r in read_jsonl(f)] == [0, 1]
    with ResultsFile(f) as rf:  # the same rule, and the torn bytes are cut off before appending
        assert [r["trial"] for r in rf.records] == [0, 1] and rf.dropped_bytes == len('{"method": "m", "tri')
        rf.append({"method": "m", "trial": 2, "outcome": "fail"})
    assert [r["trial"] for r in read_jsonl(f)] == [0, 1, 2]
    assert f.read_text().endswith("\n")


@pytest.mark.parametrize("bad,what", [("not json\n", "is not a JSON record"), ("[1, 2]\n", "is not a JSON object")])
def test_any_other_bad_line_is_an_error_naming_file_and_line(tmp_path, bad, what):
    f = tmp_path / "quick.jsonl"
    f.write_text(_line() + bad + _line(trial=1))
    with pytest.raises(RecordsError, match=rf"quick.jsonl:2 {what}"):
        read_jsonl(f)
    with pytest.raises(RecordsError, match=r"quick.jsonl:2"):
        ResultsFile(f)
    ResultsFile(tmp_path / "other.jsonl").close()  # the failed open released its lock file handle


def test_latest_keeps_the_last_record_of_each_trial_in_first_seen_order():
    recs = [{"method": "a", "trial": 0, "outcome": "error"}, {"method": "b", "trial": 0, "outcome": "success"},
            {"method": "a", "trial": 0, "outcome": "drop"}]
    got = latest_records(recs)
    assert list(got) == [("a", 0), ("b", 0)] and got[("a", 0)]["outcome"] == "drop"


def test_a_folder_holds_results_files_and_sittings_logs(tmp_path):
    (tmp_path / "quick.jsonl").write_text(_line())
    (tmp_path / "quick.runs.jsonl").write_text(json.dumps({"ran": 1}) + "\n")
    assert [f.name for f in results_files(tmp_path)] == ["quick.jsonl"]
    assert len(read_results(tmp_path)) == 1
    assert read_sittings(tmp_path / "quick.jsonl") == [{"ran": 1}]
    # other JSONL data is not a results file: a clear error, not a KeyError (--reuse reads records this way)
    other = tmp_path / "other"
    other.mkdir()
    (other / "isolated.jsonl").write_text(json.dumps({"policy": "v2", "outcome": "success"}) + "\n")
    with pytest.raises(RecordsError, match="not a benchmark record"):
        latest_records(read_results(other / "isolated.jsonl"))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(RecordsError, match="holds no <protocol>.jsonl"):
        results_files(empty)
    with pytest.raises(RecordsError, match="neither a results folder nor a .jsonl file"):
        results_files(tmp_path / "missing")


def test_the_lock_refuses_a_second_writer(tmp_path):
    with ResultsFile(tmp_path / "quick.jsonl"):
        with pytest.raises(ResultsLocked, match="being written by another run"):
            ResultsFile(tmp_path / "quick.jsonl")
    ResultsFile(tmp_path / "quick.jsonl").close()  # released


def test_a_killed_sitting_is_recovered_from_its_heartbeat(tmp_path):
    log = SittingLog(tmp_path / "quick.jsonl", "quick")
    log.beat({"ran": 3})
    assert json.loads(log.heartbeat.read_text()) == {"ran": 3}
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically, no temporary left
    SittingLog(tmp_path / "quick.jsonl", "quick").recover()  # the next sitting logs it as interrupted
    assert read_sittings(tmp_path / "quick.jsonl") == [{"ran": 3, "interrupted": True, "recovered": True}]
    assert not log.heartbeat.exists()


def test_the_report_reads_a_sitting_log_once_whatever_paths_share_it(tmp_path):
    """`bench report a/paper100.jsonl a/paper400.jsonl`: both lie beside a/paper400.runs.jsonl; its sittings are
    listed once (they were listed twice)."""
    from benchmarks.report import sittings

    for name in ("paper100.jsonl", "paper400.jsonl"):
        (tmp_path / name).write_text("")
    (tmp_path / "paper400.runs.jsonl").write_text('{"ran": 2}\n{"ran": 0}\n{"ran": 5}\n')
    paths = [tmp_path / "paper100.jsonl", tmp_path / "paper400.jsonl", tmp_path]
    assert sittings(paths, "paper400") == [{"ran": 2}, {"ran": 5}]
    assert sittings(paths, "paper100") == []
