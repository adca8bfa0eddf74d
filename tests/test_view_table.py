"""The view-outcome table's statistics (benchmarks.view_table_stats) on synthetic tables whose truth is known."""
import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import view_table_stats as vt
from policies.views.base import ViewSelector


def _draw(p, seeds, rng):
    return (rng.random((len(p), seeds)) < np.asarray(p)[:, None]).astype(float)


def test_crossfit_ceiling_is_unbiased_and_the_naive_max_is_not():
    rng = np.random.default_rng(0)
    # every candidate p = 0.5: any choice scores 0.5, so the honest ceiling is 0.5; the naive max is far above
    draws = [_draw([0.5] * 8, 6, rng) for _ in range(4000)]
    cross = np.mean([vt.crossfit_best(y) for y in draws])
    naive = np.mean([vt.naive_best(y) for y in draws])
    assert cross == pytest.approx(0.5, abs=0.012)  # 4000 tables: standard error ~0.005
    assert naive > 0.7
    # unequal candidates: the target is the true p of the candidate a 3-seed choice picks, computed apart
    p = np.array([0.9, 0.7, 0.6, 0.3, 0.2, 0.1])
    target = []
    for _ in range(4000):
        m = _draw(p, 3, rng).mean(axis=1)
        target.append(p[m == m.max()].mean())
    est = np.mean([vt.crossfit_best(_draw(p, 6, rng)) for _ in range(4000)])
    assert est == pytest.approx(np.mean(target), abs=0.015)
    assert est <= p.max() + 0.01  # conservative: never above the true best
    assert np.mean([vt.naive_best(_draw(p, 6, rng)) for _ in range(2000)]) > p.max() + 0.02


def test_floor_spread_and_summary():
    rng = np.random.default_rng(1)
    p = np.array([0.8, 0.5, 0.2, 0.5])
    ys = [_draw(p, 8, rng) for _ in range(3000)]
    assert np.mean([vt.between_candidate_variance(y) for y in ys]) == pytest.approx(p.var(ddof=1), abs=0.004)
    assert np.mean([vt.seed_variance(y) for y in ys]) == pytest.approx((p * (1 - p)).mean(), abs=0.004)
    tables = {t: ys[t] for t in range(200)}
    no_view = {t: (rng.random(8) < 0.3).astype(float) for t in range(200)}
    s = vt.summarize(tables, no_view)
    assert s.trials == 200 and s.no_view_sr == pytest.approx(0.3, abs=0.04)
    assert s.random_view_sr == pytest.approx(p.mean(), abs=0.02)
    assert s.floor_sr < s.random_view_sr < s.ceiling_sr < s.naive_ceiling_sr
    assert s.headroom == pytest.approx(s.ceiling_sr - s.no_view_sr)


def test_offline_score_of_a_fixed_candidate_equals_its_table_entries():
    rng = np.random.default_rng(2)
    candidates = {t: sorted(rng.choice(128, 5, replace=False).tolist()) for t in range(10)}
    tables = {t: _draw(rng.random(5), 4, rng) for t in range(10)}
    for k in range(5):
        score = vt.offline_score(tables, candidates, {t: candidates[t][k] for t in range(10)})
        assert score.per_trial == {t: pytest.approx(tables[t][k].mean()) for t in range(10)}
        assert score.sr == pytest.approx(np.mean([tables[t][k].mean() for t in range(10)]))
        assert score.regret == pytest.approx(score.ceiling_sr - score.sr)
    with pytest.raises(ValueError, match="not one of the table's candidates"):
        vt.offline_score(tables, candidates, {0: 999})
    with pytest.raises(ValueError, match="not in the table"):
        vt.offline_score(tables, candidates, {77: candidates[0][0]})


@pytest.mark.parametrize("bad, match", [
    (np.ones(4), "candidates, seeds"), (np.full((2, 4), 0.5), "1 \\(success\\) or 0"), (np.ones((3, 1)), "at least 2"),
])
def test_bad_tables(bad, match):
    with pytest.raises(ValueError, match=match):
        vt.crossfit_best(bad)


class LowestSelector(ViewSelector):
    """Takes the lowest candidate index offered: the table's first candidate (spread_subset keeps the ends)."""

    name = "lowest"

    def score(self, observation):
        return -np.arange(len(observation["candidate_mask"]), dtype=float)


class HighestSelector(LowestSelector):
    name = "highest"

    def score(self, observation):
        return np.arange(len(observation["candidate_mask"]), dtype=float)


def _oneview_like(tmp_path) -> Path:
    """A procedural protocol of one trial shaped like ``oneview``: 1 initial view, 1 chosen view, restore_after_reset."""
    path = tmp_path / "tiny1.toml"
    path.write_text('[protocol]\nname = "tiny1"\nseed = 0\n\n[scenes]\nobject_set = "procedural"\n'
                    'dir = "assets/scenes/procedural"\nids = [0]\n\n[targets]\nper_scene = 1\n\n[trials]\n'
                    'per_target = 1\n\n[env]\nnum_initial_views = 1\nview_budget = 1\nrestore_after_reset = true\n')
    return path


def test_a_table_trial_on_the_simulator_is_the_runners_own_continuation(tmp_path):
    """One trial, 2 views x 2 grasp seeds with the antipodal grasp, built through the runner and read back as arrays.
    On a restore_after_reset protocol, the runner's trial of a selector that takes a table candidate is, bit for bit,
    that candidate's seed-0 cell (outcome, reason, p_S); offline choices score their rows."""
    from benchmarks.runner import run
    from benchmarks.view_table import load_table, spread_subset
    from benchmarks.view_table_scores import (choices_path, offline_choices, read_choices, score_selectors,
                                              scores_markdown, table_doc_markdown)
    from benchmarks.view_table_stats import offline_score

    proto = _oneview_like(tmp_path)
    s = run(proto, ["table:2x2+antipodal"], tmp_path / "a", workers=0, progress=False)
    (rec,) = s.records
    assert rec["outcome"] == "table" and rec["method"] == "table:2x2+antipodal", rec.get("traceback")
    tab = rec["table"]
    assert len(tab["candidates"]) == 2 and len(tab["views"]) == 2 and len(tab["no_view"]["outcomes"]) == 2
    assert tab["grasp_seeds"][0] == rec["seed"]  # seed 0 is the runner's grasp seed
    loaded = load_table(tmp_path / "a")
    assert loaded.outcomes[0].shape == (2, 2) and loaded.no_view[0].shape == (2,)
    assert loaded.candidates[0] == tab["candidates"]
    assert spread_subset(np.array([0, 1, 1, 0, 1, 1, 1]), 3) == [1, 4, 6]
    for cls, row in ((LowestSelector, 0), (HighestSelector, 1)):
        online = run(proto, [f"{__name__}:{cls.__name__}+antipodal"], tmp_path / cls.__name__, workers=0,
                     progress=False).records[0]
        cell = tab["views"][row]
        assert online["views"][-1] == cell["candidate"]
        assert (online["outcome"], online["reason"]) == (cell["outcomes"][0], cell["reasons"][0])
        assert online["p_success"] == cell["p_success"][0]
        # offline: the selector chooses from the table trial's own observation, and scores exactly that row
        choices = offline_choices(loaded, cls(), proto)
        assert choices == {0: tab["candidates"][row]}
        assert offline_score(loaded.outcomes, loaded.candidates, choices).sr == pytest.approx(loaded.outcomes[0][row].mean())
    # registered selectors by name, their choices kept beside the table and read back for the figures
    cpath = choices_path(tmp_path / "a" / "tiny1.jsonl")
    assert cpath.name == "tiny1.choices.json"
    got = score_selectors(loaded, proto, ["random"], cpath)
    assert set(got) == {"random"} and got["random"][0] in tab["candidates"]
    assert score_selectors(loaded, proto, ["random"], cpath) == got  # nothing left to choose: read back, no reset
    md = scores_markdown(loaded, read_choices(cpath, loaded))
    assert "| random | 1 |" in md and "| ceiling (cross-fitted) | 1 |" in md and "| no extra view | 1 |" in md
    assert md in table_doc_markdown(loaded, read_choices(cpath, loaded))
    with pytest.raises(ValueError, match="did you mean 'random'"):
        score_selectors(loaded, proto, ["randm"], cpath)
    # the command line writes the same block into a page's markers, and says so when the page has none
    from benchmarks import view_table_cli

    doc = tmp_path / "page.md"
    doc.write_text("# page\n\n<!-- bench-table:tiny1 -->\nold\n<!-- /bench-table:tiny1 -->\n")
    args = ["--protocol", str(proto), "--candidates", "2", "--grasp", "antipodal", "--out", str(tmp_path / "a"),
            "--summary", "--doc", str(doc)]
    assert view_table_cli.main(args) == 0
    assert table_doc_markdown(loaded, read_choices(cpath, loaded)) in doc.read_text() and "\nold\n" not in doc.read_text()
    doc.write_text("# no block\n")
    assert view_table_cli.main(args) == 2
    # --summary without --grasp reads the file's one table of that shape, whatever its grasp policy (the committed
    # tables were made with the default of their day); a shape the file lacks is still an error
    bare = ["--protocol", str(proto), "--out", str(tmp_path / "a"), "--summary", "--no-progress"]
    assert view_table_cli.main([*bare, "--candidates", "2"]) == 0
    assert view_table_cli.main([*bare, "--candidates", "3"]) == 2
    # the table as the samples of `train bandit`: the trial's own observation, its candidates and success rates;
    # the fitted agent is an ordinary rl: selector, which chooses among the table's candidates
    from benchmarks import table_bandit
    from policies.views.registry import make_selector

    samples, k, slots = table_bandit.table_samples(loaded, proto, progress=False)
    assert (len(samples), k, slots) == (1, 128, 2)  # one trial; the env's 128 candidates; 1 initial + 1 chosen view
    assert samples[0].actions.tolist() == tab["candidates"]
    assert samples[0].rewards.tolist() == pytest.approx(loaded.outcomes[0].mean(axis=1).tolist())
    agent = tmp_path / "bandit"
    assert table_bandit.main(["--table", str(tmp_path / "a"), "--protocol", str(proto), "--out", str(agent),
                              "--epochs", "2", "--val-fraction", "0", "--no-progress"]) == 0
    assert json.loads((agent / "config.json").read_text())["grasp_policy"] == "antipodal"
    assert offline_choices(loaded, make_selector(f"rl:{agent}"), proto)[0] in tab["candidates"]
    assert table_bandit.main(["--table", str(tmp_path / "a"), "--out", str(agent)]) == 2  # tiny1 is not shipped


def test_table_method_strings():
    from benchmarks.methods import MethodError, parse_method
    from benchmarks.view_table import TableSpec, parse_table_selector

    m = parse_method("table:8x4+antipodal")
    assert (m.selector, m.grasp) == ("table:8x4", "antipodal") and parse_table_selector(m.selector) == TableSpec(8, 4)
    assert parse_method("table:3x2").name == "table:3x2+ebm-v2-centred"
    with pytest.raises(MethodError, match="table:KxR"):
        parse_method("table:8+antipodal")
    with pytest.raises(MethodError, match="seeds must be in"):
        parse_method("table:8x1+antipodal")
    assert parse_table_selector("random") is None


def test_a_killed_table_build_resumes_without_losing_or_repeating_a_trial(tmp_path):
    """kill -9 of `activegrasp bench table` (the CLI, its worker with it) after its first trial; the next sitting
    runs only what is missing, and the table loads with every trial once."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from benchmarks.view_table import load_table

    root = Path(__file__).resolve().parents[1]
    proto = tmp_path / "killtable.toml"
    proto.write_text('[protocol]\nname = "killtable"\nseed = 0\n\n[scenes]\nobject_set = "procedural"\n'
                     'dir = "assets/scenes/procedural"\nids = [4, 5]\n\n[targets]\nper_scene = 1\n\n'
                     '[trials]\nper_target = 1\n\n[env]\n')
    out = tmp_path / "tables"
    cmd = [sys.executable, "-m", "benchmarks.cli", "bench", "table", "--protocol", str(proto), "--candidates", "1",
           "--seeds", "2", "--grasp", "antipodal", "--out", str(out), "--workers", "1", "--no-progress"]
    heartbeat = out / "killtable.sitting.json"
    proc = subprocess.Popen(cmd, cwd=root, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and proc.poll() is None:
            if heartbeat.exists() and json.loads(heartbeat.read_text())["ran"] >= 1:
                break
            time.sleep(0.2)
        assert proc.poll() is None, f"the build ended before it was killed: {proc.stderr.read().decode()[-2000:]}"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        proc.stderr.close()
    path = out / "killtable.jsonl"
    first = path.read_text().splitlines()
    assert len(first) == 1
    done = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=400)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "ran 1 table trials" in done.stdout and "1 were already done" in done.stdout
    lines = path.read_text().splitlines()
    assert lines[: len(first)] == first
    assert sorted(json.loads(x)["trial"] for x in lines) == [0, 1]
    table = load_table(path, "table:1x2+antipodal")
    assert sorted(table.outcomes) == [0, 1] and all(y.shape == (1, 2) for y in table.outcomes.values())


def test_online_sr_beside_the_offline_score(tmp_path):
    """bench report --table: a method's offline SR is its selector's chosen rows, on the trials both cover; a method
    of another grasp policy, or whose selector was not scored, says so instead of a number."""
    from benchmarks.view_table import LoadedTable
    from benchmarks.view_table_scores import online_offline_markdown, table_for_report

    rng = np.random.default_rng(3)
    trials = range(6)
    table = LoadedTable("occ", "table:3x2+ebm-centred", {t: _draw([0.9, 0.5, 0.1], 2, rng) for t in trials},
                        {t: np.zeros(2) for t in trials}, {t: [4, 40, 90] for t in trials}, [])
    choices = {"fixed": {t: 40 for t in trials}}
    recs = [{"method": m, "selector": sel, "grasp_policy": g, "trial": t, "outcome": "success" if t % 2 else "drop"}
            for m, sel, g in (("fixed+ebm-centred", "fixed", "ebm-centred"), ("fixed+antipodal", "fixed", "antipodal"),
                              ("other+ebm-centred", "other", "ebm-centred"),
                              ("random10+ebm-centred", "fixed", "ebm-centred")) for t in range(8)]
    md = online_offline_markdown(recs, table, choices)
    rows = {line.split(" | ")[0].lstrip("| "): line.split(" | ") for line in md.splitlines() if "+" in line[:30]}
    want = 100 * np.mean([table.outcomes[t][1].mean() for t in trials])
    ceiling = 100 * np.mean([vt.crossfit_best(table.outcomes[t]) for t in trials])
    assert rows["fixed+ebm-centred"][1:5] == ["8", "50.0 %", "6", "50.0 %"]
    assert rows["fixed+ebm-centred"][5] == f"{want:.1f} %"
    assert rows["fixed+ebm-centred"][6] == f"{ceiling - want:.1f} pts"
    assert "table of `ebm-centred`, not `antipodal`" in rows["fixed+antipodal"][5]
    assert "bench table --score other" in rows["other+ebm-centred"][5]
    assert "8 more views than the protocol" in rows["random10+ebm-centred"][5]  # never scored as one view
    # two tables of the protocol, one per grasp policy: each method is scored on its own policy's table
    other = LoadedTable("occ", "table:3x2+antipodal", {t: _draw([0.2, 0.3, 0.7], 2, rng) for t in trials[:4]},
                        {t: np.zeros(2) for t in trials[:4]}, {t: [4, 40, 90] for t in trials[:4]}, [])
    md2 = online_offline_markdown(recs, [(table, choices), (other, {"fixed": {t: 90 for t in trials[:4]}})])
    rows2 = {line.split(" | ")[0].lstrip("| "): line.split(" | ") for line in md2.splitlines() if "+" in line[:30]}
    assert rows2["fixed+ebm-centred"] == rows["fixed+ebm-centred"]
    assert rows2["fixed+antipodal"][3] == "4" and rows2["fixed+antipodal"][5] == \
        f"{100 * np.mean([other.outcomes[t][2].mean() for t in trials[:4]]):.1f} %"
    assert "`table:3x2+antipodal`, 4 trials" in md2.splitlines()[0]
    md3 = online_offline_markdown([dict(r, method="x+ebm", grasp_policy="ebm") for r in recs[:2]],
                                  [(table, choices), (other, {})])
    assert "tables of `ebm-centred`, `antipodal`, not `ebm`" in md3
    with pytest.raises(FileNotFoundError, match="no such file or folder"):
        table_for_report("/nonexistent/tables", "occ")
    assert table_for_report(Path(__file__).parent, "occ") is None  # a folder without occ.jsonl
    (tmp_path / "occ.jsonl").write_text("")  # a table build stopped before its first trial: no offline column
    assert table_for_report(tmp_path, "occ") is None


def test_two_scorers_writing_one_choices_file_keep_each_others_choices(tmp_path):
    """The choices file is merged under a lock after every trial: a scorer of a slow selector and one of the fast
    ones may run at once (each re-reads the file before writing)."""
    import json

    from benchmarks.view_table_scores import _merge

    path = tmp_path / "p.choices.json"
    header = {"protocol": "p", "table": "table:6x2+x", "bits_key": "hostA"}
    _merge(path, header, {"activegrasp": {"0": (3, 30.0)}})
    _merge(path, header, {"random": {"0": (1, 0.0), "1": (5, 0.0)}})  # the other scorer, started before
    _merge(path, dict(header, bits_key="hostB"), {"activegrasp": {"1": (2, 31.0)}})
    data = json.loads(path.read_text())
    assert data["selectors"]["activegrasp"]["trials"] == {"0": 3, "1": 2}
    assert data["selectors"]["random"]["trials"] == {"0": 1, "1": 5}
    assert data["bits_key"] == "hostA+hostB" and not list(tmp_path.glob("*.tmp"))


def test_best_fixed_position_is_cross_fitted_on_a_synthetic_table():
    """A fixed table position chosen on half of the seeds over all trials and scored on the other half: unbiased
    when every position is alike (the naive best position is not), and it finds the better position when there is
    one. Margins: 300 trials x 2 seeds, means over 200 synthetic tables (standard error about 0.002)."""
    import numpy as np

    from benchmarks.view_table_stats import crossfit_best_position

    rng = np.random.default_rng(5)
    alike, better, naive = [], [], []
    for _ in range(200):
        ys = [(rng.random((4, 2)) < 0.3).astype(float) for _ in range(300)]
        alike.append(crossfit_best_position(ys)[0])
        naive.append(np.stack(ys).mean(axis=(0, 2)).max())
        p = np.array([0.45, 0.3, 0.3, 0.3])[:, None]
        better.append(crossfit_best_position([(rng.random((4, 2)) < p).astype(float) for _ in range(300)])[0])
    assert abs(np.mean(alike) - 0.3) < 0.006 and np.mean(naive) - 0.3 > 0.01
    assert abs(np.mean(better) - 0.45) < 0.006
    ys = [np.ones((4, 2)), np.ones((4, 2)), np.ones((3, 2))]  # the odd-sized trial is left out
    assert crossfit_best_position(ys) == (1.0, 2)


@pytest.mark.parametrize("signal_, code, said", [(None, 130, "interrupted"), ("term", 143, "terminated (SIGTERM)")])
def test_a_stopped_table_build_says_how_to_resume(tmp_path, monkeypatch, capsys, signal_, code, said):
    """Ctrl-C (or SIGTERM) during ``bench table`` stops like ``bench run``: one line that says the finished trials
    are kept and the same command resumes, the exit status of the signal, no traceback, SIGTERM's handler back."""
    import signal as sig

    from benchmarks import runner, view_table_cli

    def stopped_run(*args, **kwargs):
        if signal_ == "term":
            runner._raise_terminated(sig.SIGTERM, None) if sig.getsignal(sig.SIGTERM) is runner._raise_terminated \
                else pytest.fail("bench table did not turn SIGTERM into an orderly stop")
        raise KeyboardInterrupt

    monkeypatch.setattr(view_table_cli, "run", stopped_run)
    before = sig.getsignal(sig.SIGTERM)
    rc = view_table_cli.main(["--protocol", "quick", "--out", str(tmp_path / "tables"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == code and said in err and "same command resumes" in err and str(tmp_path / "tables") in err
    assert "Traceback" not in err and sig.getsignal(sig.SIGTERM) == before


def test_offline_activegrasp_scores_with_the_tables_grasp_model():
    """Offline, as online (``benchmarks.methods.build``), ActiveGrasp's gain uses the model that grasped the table's
    rows: on a v2 table it scores with v2, a pinned variant keeps v1, and a selector without a model is untouched."""
    from benchmarks.view_table import LoadedTable
    from benchmarks.view_table_scores import _share_grasp_model
    from policies.grasping.registry import make_grasp_policy
    from policies.views.registry import make_selector

    v1, v2 = (make_grasp_policy(n).checkpoint_sha256 for n in ("ebm-centred", "ebm-v2-centred"))
    assert v1 != v2
    sels = {n: make_selector(n) for n in ("activegrasp", "activegrasp-v1model", "random")}
    assert sels["activegrasp"].model_sha256 == v1  # its own default file, before the table's policy is shared
    _share_grasp_model(LoadedTable("occluded", "table:6x2+ebm-v2-centred", {}, {}, {}, []), sels.values())
    assert sels["activegrasp"].model_sha256 == v2 and sels["activegrasp-v1model"].model_sha256 == v1
    assert sels["random"].model_sha256 is None


def test_table_doc_block_is_named_by_block(tmp_path, capsys):
    """``bench table --summary --doc PATH --block NAME`` writes the table into ``<!-- bench-table:NAME -->`` (a second
    table of a protocol, made with another grasp policy, has a block of its own); a missing block is a clear error."""
    import json

    from benchmarks import view_table_cli

    out = tmp_path / "tables"
    out.mkdir()
    recs = [{"protocol": "quick", "method": "table:2x2+antipodal", "selector": "table:2x2", "trial": t,
             "outcome": "success", "table": {"views": [{"candidate": 3, "outcomes": ["success", "drop"]},
                                                        {"candidate": 9, "outcomes": ["fail", "fail"]}],
                                              "no_view": {"outcomes": ["drop", "success"]}}} for t in range(3)]
    (out / "quick.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    doc = tmp_path / "results.md"
    doc.write_text("<!-- bench-table:quick-b -->\nold\n<!-- /bench-table:quick-b -->\n")
    args = ["--protocol", "quick", "--out", str(out), "--summary", "--candidates", "2", "--doc", str(doc)]
    assert view_table_cli.main(args) == 2  # no 'quick' block in the file
    assert "no '<!-- bench-table:quick -->'" in capsys.readouterr().err
    assert view_table_cli.main([*args, "--block", "quick-b"]) == 0
    text = doc.read_text()
    assert "\nold\n" not in text and "**quick**, `table:2x2+antipodal`" in text and "| trials | 3 |" in text
