"""The generated result tables of docs/results.md: `activegrasp bench report ... --doc` writes them there, and the
committed blocks are what the committed records give. The README's leaderboard headline quotes rows of them."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

from benchmarks import report as rp

ROOT = Path(__file__).resolve().parents[1]
PROTOCOLS = ("paper100", "paper400", "occluded")  # the committed result folders under results/


def test_doc_without_a_path_targets_the_results_page(tmp_path, monkeypatch):
    doc = tmp_path / rp.RESULTS_DOC
    doc.parent.mkdir(parents=True)
    doc.write_text("# r\n\n<!-- bench-report:paper100 -->\nold\n<!-- /bench-report:paper100 -->\n")
    monkeypatch.chdir(tmp_path)
    assert rp.main([str(ROOT / "results" / "paper100"), "--out", str(tmp_path / "out"), "--no-plots", "--doc"]) == 0
    text = doc.read_text()
    assert "\nold\n" not in text and "**paper100** (protocol hash" in text  # the placeholder line is replaced


def test_the_committed_result_blocks_are_up_to_date(tmp_path):
    assert rp.RESULTS_DOC == "docs/results.md"
    committed = (ROOT / rp.RESULTS_DOC).read_text()
    for proto in PROTOCOLS:
        assert committed.count(rp.README_MARK[0].format(proto)) == 1 == committed.count(rp.README_MARK[1].format(proto))
    copy = tmp_path / "results.md"
    shutil.copy(ROOT / rp.RESULTS_DOC, copy)
    folders = [str(ROOT / "results" / p) for p in PROTOCOLS]
    tables = str(ROOT / "results" / "tables")  # occluded's block has the online-beside-offline table
    assert rp.main([*folders, "--out", str(tmp_path / "out"), "--no-plots", "--doc", str(copy), "--table", tables]) == 0
    assert copy.read_text() == committed, (f"{rp.RESULTS_DOC} is out of date: rerun `activegrasp bench report "
                                           f"{' '.join('results/' + p for p in PROTOCOLS)} --table results/tables --doc`")


def test_the_readme_headline_quotes_the_generated_rows():
    readme = (ROOT / "README.md").read_text()
    assert "bench-report:" not in readme  # the generated blocks live in docs/results.md only
    rows = [line for line in readme.splitlines() if re.match(r"\| \S+ \| \d+ \| \d+ \| .* % \|", line)]
    assert len(rows) >= 3
    results = (ROOT / rp.RESULTS_DOC).read_text().splitlines()
    for row in rows:
        assert row in results, f"README row not in {rp.RESULTS_DOC}: {row}"


TABLES = {"paper100": "tables", "oneview": "tables", "occluded": "tables", "occluded-v2": "tables/v2",
          "sideview": "tables/v2"}
"""docs block -> the folder under results/ of the committed view-outcome table it shows (v2's: results/tables/v2)."""


def test_the_committed_table_blocks_are_up_to_date():
    """docs/results.md's view-outcome table blocks are what the committed table and choices files give (no
    simulator: the offline choices are read from the choices file)."""
    from benchmarks import view_table_scores as vs
    from benchmarks.view_table import load_table

    committed = (ROOT / rp.RESULTS_DOC).read_text()
    for name, folder in TABLES.items():
        start, end = (m.format(name) for m in vs.TABLE_MARK)
        assert committed.count(start) == 1 == committed.count(end)
        block = committed[committed.index(start) + len(start): committed.index(end)].strip("\n")
        proto = name.split("-v")[0]
        path = ROOT / "results" / folder / f"{proto}.jsonl"
        table = load_table(path)
        text = vs.table_doc_markdown(table, vs.read_choices(vs.choices_path(path), table)).rstrip("\n")
        block_arg = "" if name == proto else f" --block {name}"
        assert block == text, (f"the {name} table block of {rp.RESULTS_DOC} is out of date: rerun `activegrasp bench "
                               f"table --protocol {proto} --out results/{folder} --summary --doc{block_arg}`")
