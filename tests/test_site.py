"""The results website (``bench report --html``, :mod:`benchmarks.site`), built from real records and opened in
headless Chromium.

``tests/fixtures/site/quick.jsonl`` holds real records of the ``quick`` protocol (3 methods x 4 procedural
trials, from ``bench run``; its README says how they were made). The module's site re-runs trial 0 of two of
them for thumbnails (the real trial worker, in two worker processes; a few seconds). The browser tests need
Debian's ``chromium`` (``.ci/run`` installs it): without it they skip here and fail in CI.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from benchmarks import report
from benchmarks.records import read_jsonl
from benchmarks.site import SiteConfig, SiteError, build_site
from benchmarks.site.data import disagree, group_data, load_groups, parse_trials
from benchmarks.site.page import DATA_ID
from activegrasp_env.geometry import grasp_sketch_points as grasp_points
from benchmarks.trial_drawing import file_stem, project

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "fixtures" / "site" / "quick.jsonl"
DRAWN = ("random+antipodal", "top+antipodal")
"""The methods whose trial 0 the module's site re-renders."""
SVG_NS = "http://www.w3.org/2000/svg"


def page_data(index: Path) -> dict:
    text = index.read_text(encoding="utf-8")
    m = re.search(rf'<script type="application/json" id="{DATA_ID}">(.*?)</script>', text, re.S)
    assert m, "the page holds no data element"
    return json.loads(m[1])


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    rc = report.main([str(FIXTURE), "--html", str(out), "--trials", "0", "--thumbnail-methods", *DRAWN, "--no-progress",
                      "--workers", "2"])  # two spawned worker processes (the runner's backend), one trial each
    assert rc == 0
    return out


# ------------------------------------------------------------------------------------------------- the files
def test_site_holds_the_reports_figures_and_the_thumbnails(site):
    data = page_data(site / "index.html")
    (g,) = data["groups"]
    recs = read_jsonl(FIXTURE)
    assert g["protocol"] == "quick" and g["protocol_hash"] == recs[0]["protocol_hash"] and g["version"] == "0.1.0"
    rows = {s.method: s for s in report.summarize(recs)}
    assert [m["method"] for m in g["methods"]] == list(rows)
    for m in g["methods"]:
        s = rows[m["method"]]
        assert (m["success"], m["drop"], m["fail"], m["invalid"], m["trials"]) == (s.success, s.drop, s.fail, s.invalid, s.trials)
        assert m["sr_low"] == pytest.approx(s.sr_low) and m["sr_high"] == pytest.approx(s.sr_high)
        assert (m["ece"] is None) == (s.ece_n == 0)
    assert len(g["pairs"]) == 3 and len(g["trials"]) == 4
    assert set(g["plots"]) == {"sr", "reliability", "times"} and all((site / p).is_file() for p in g["plots"].values())
    assert set(g["renders"]) == {"0"} and set(g["renders"]["0"]) == set(DRAWN)
    by_key = {(r["method"], r["trial"]): r for r in recs}
    for method, entry in g["renders"]["0"].items():
        rec = by_key[method, 0]
        assert 3 <= len(entry["views"]) <= 4  # 2 initial views + the chosen ones the env took (2 on this host)
        for v in entry["views"]:
            for kind in ("rgb", "depth"):
                with Image.open(site / v[kind]) as im:
                    assert im.format == "JPEG" and im.size == (128, 128)
        assert entry["grasp_drawn"] and entry["views"][-1]["label"].endswith("+ grasp")
        cap = entry["cap"]
        assert len(cap["xy"]) == len(cap["reachable"]) == 128 and cap["chosen"] == entry["rerun"]["views"]
        assert all(s is None or len(s) == 128 for s in cap["scores"])
        assert entry["host"] in ("same", "other")  # the fixture's records carry host facts
        if entry["host"] == "same":  # the host that made the records (as the runner keys it): the same episode
            assert entry["differences"] == [], entry["differences"]
            assert entry["rerun"]["outcome"] == rec["outcome"] and cap["chosen"] == rec["views"]
            assert len(entry["views"]) == rec["views_taken"] == 4


def test_a_second_build_reuses_the_thumbnails(site, tmp_path):
    """Thumbnails already drawn for the same records are shown again and not redrawn (a build that re-runs nothing
    takes seconds); drawings of other records are not shown."""
    out = tmp_path / "again"
    shutil.copytree(site, out)
    before = {p: p.stat().st_mtime_ns for p in (out / "thumbs").rglob("*.jpg")}
    for cfg in (SiteConfig(out=out, trials=[0], methods=list(DRAWN), plots=False, progress=False),
                SiteConfig(out=out, plots=False, progress=False)):  # asked for again, or not asked for at all
        result = build_site([FIXTURE], cfg)
        assert result.seconds < 5
        assert {p: p.stat().st_mtime_ns for p in (out / "thumbs").rglob("*.jpg")} == before
        assert set(page_data(out / "index.html")["groups"][0]["renders"]["0"]) == set(DRAWN)
    changed = tmp_path / "changed.jsonl"  # trial 0 of random+antipodal recorded otherwise: its drawing is stale
    changed.write_text("".join(json.dumps({**r, "views": [1, 2]} if (r["method"], r["trial"]) == (DRAWN[0], 0) else r) + "\n"
                               for r in read_jsonl(FIXTURE)))
    build_site([changed], SiteConfig(out=out, plots=False, progress=False))
    assert set(page_data(out / "index.html")["groups"][0]["renders"]["0"]) == {DRAWN[1]}


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs: list[tuple[str, str, str]] = []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("src", "href", "srcset", "action", "poster", "data") and v:
                self.refs.append((tag, k, v))


def _no_external(text: str, where: str) -> None:
    scrubbed = text.replace(SVG_NS, "")
    for pattern in (r"https?:", r"(?<![\w/])//[\w.-]+\.\w", r"@import", r"url\(", r"\bfetch\(", r"XMLHttpRequest"):
        hit = re.search(pattern, scrubbed)
        assert hit is None, f"{where}: {pattern!r} at {scrubbed[max(0, hit.start() - 60): hit.end() + 60]!r}"


def test_the_page_names_no_external_url(site):
    text = (site / "index.html").read_text(encoding="utf-8")
    _no_external(text, "index.html")
    parser = _Refs()
    parser.feed(text)
    for tag, attr, ref in parser.refs:
        assert not re.match(r"^[a-z][a-z0-9+.-]*:|^//", ref, re.I), f"<{tag} {attr}={ref!r}> is not a relative path"


# ----------------------------------------------------------------------------------------------- bad input
def _cli(capsys, *argv) -> tuple[int, str]:
    rc = report.main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def test_bad_input_gets_a_clear_message(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    rc, err = _cli(capsys, empty, "--html", tmp_path / "s")
    assert rc == 2 and "holds no <protocol>.jsonl results file" in err
    (empty / "quick.jsonl").write_text("")
    rc, err = _cli(capsys, empty, "--html", tmp_path / "s")
    assert rc == 2 and "quick.jsonl: no records (an empty results file)" in err
    (empty / "quick.jsonl").write_text('{"a": 1}\n')
    rc, err = _cli(capsys, empty, "--html", tmp_path / "s")
    assert rc == 2 and "record 1 is not a benchmark trial record" in err
    (empty / "quick.jsonl").write_text('{"a": \n')
    rc, err = _cli(capsys, empty, "--html", tmp_path / "s")
    assert rc == 2 and "quick.jsonl:1 is not a JSON record" in err
    for argv, msg in ((["--trials", "3-1"], "runs backwards"), (["--trials", "x"], "'x' is not a trial index"),
                      (["--thumbnails", "-1"], "thumbnails must be an integer >= 0"),
                      (["--thumbnail-methods", "random+antipdal"], "are not methods of these records"),
                      (["--workers", "0"], "workers must be an integer >= 1")):
        rc, err = _cli(capsys, FIXTURE, "--html", tmp_path / "s", "--no-plots", *argv)
        assert rc == 2 and msg in err, err
    (tmp_path / "file").write_text("")
    rc, err = _cli(capsys, FIXTURE, "--html", tmp_path / "file")
    assert rc == 2 and "is not a folder" in err
    with pytest.raises(SystemExit) as e:
        report.main([str(FIXTURE), "--thumbnails", "1"])
    assert e.value.code == 2 and "belong to --html DIR" in capsys.readouterr().err


def test_a_torn_last_line_is_left_out_and_said(tmp_path, capsys):
    d = tmp_path / "res"
    d.mkdir()
    torn = b'{"protocol": "quick", "method": "rand'
    (d / "quick.jsonl").write_bytes(FIXTURE.read_bytes() + torn)
    rc, err = _cli(capsys, d, "--html", tmp_path / "s", "--no-plots", "--thumbnails", "0")
    assert rc == 0 and f"its last line ({len(torn)} bytes) has no newline" in err
    data = page_data(tmp_path / "s" / "index.html")
    assert len(data["warnings"]) == 1 and "a run was killed while writing" in data["warnings"][0]
    assert sum(m["trials"] for m in data["groups"][0]["methods"]) == 12


def test_two_protocol_versions_are_shown_apart(tmp_path, capsys):
    recs = read_jsonl(FIXTURE)
    other = tmp_path / "other"
    other.mkdir()
    tricky = "</script><!-- <b>held</b> & \u2028"  # text that would end or break the page's data element if not escaped
    (other / "quick.jsonl").write_text("".join(json.dumps({**r, "protocol_hash": "0123456789abcdef", "reason": tricky}) + "\n"
                                               for r in recs[:6]))
    rc, err = _cli(capsys, FIXTURE, other, "--html", tmp_path / "s", "--no-plots", "--thumbnails", "0")
    assert rc == 0 and "has records of 2 versions" in err and "shown apart, never merged" in err
    groups = page_data(tmp_path / "s" / "index.html")["groups"]
    assert [(g["protocol_hash"], sum(m["trials"] for m in g["methods"])) for g in groups] == \
        [(recs[0]["protocol_hash"], 12), ("0123456789abcdef", 6)]
    assert len({g["key"] for g in groups}) == 2
    assert {run["reason"] for row in groups[1]["trials"] for run in row["runs"].values()} == {tricky}
    # the group of a protocol file that does not match the records draws no thumbnails, and says why
    result = build_site([other], SiteConfig(out=tmp_path / "s2", thumbnails=1, plots=False, progress=False))
    (g,) = page_data(result.index)["groups"]
    assert g["renders"] == {} and "its trials changed since the run" in g["notes"][0]


# ------------------------------------------------------------------------------------------------- pieces
def test_grasp_drawing_geometry():
    """A grasp 0.4 m straight ahead of an identity camera projects onto the principal point, its fingertips
    symmetric about it along the image's y axis (the grasp frame's closing axis), the approach line towards it."""
    K = np.array([[200.0, 0, 128], [0, 200.0, 128], [0, 0, 1]])
    row = [0, 0, 0.4, 0, 0, 0, 1, 0.04]  # identity orientation: closing along y, approach along +z (away)
    uv, front = project(grasp_points(row, 0.06), np.eye(4), K)
    assert front.all()
    np.testing.assert_allclose(uv[2] + 0.5, [128, 128])
    np.testing.assert_allclose(uv[:2] + 0.5, [[128, 128 - 200 * 0.02 / 0.4], [128, 128 + 200 * 0.02 / 0.4]])
    np.testing.assert_allclose(uv[3] + 0.5, [128, 128])  # the approach point lies on the optical axis too
    _, front = project(grasp_points([0, 0, -0.4, 0, 0, 0, 1, 0.04]), np.eye(4), K)
    assert not front.any()


def test_trial_lists_and_disagreement_on_committed_records():
    assert parse_trials("37") == [37] and parse_trials("1,5, 9") == [1, 5, 9] and parse_trials("0-3,7") == [0, 1, 2, 3, 7]
    (g,) = load_groups([ROOT / "results" / "occluded"])[0]
    data = group_data(g)
    recs = g.records
    by_trial: dict[int, set] = {}
    for r in recs:
        if r["outcome"] != "error":
            by_trial.setdefault(int(r["trial"]), set()).add(r["outcome"] == "success")
    expect = {t for t, s in by_trial.items() if len(s) > 1}
    assert {row["trial"] for row in data["trials"] if row["disagree"]} == expect and 0 < len(expect) < len(by_trial)
    assert not disagree({"a": {"outcome": "success"}, "b": {"outcome": "error"}})
    assert file_stem("random+ebm") != file_stem("random_ebm") and re.fullmatch(r"[\w.-]+", file_stem("rl:runs/a b+ebm"))


# ---------------------------------------------------------------------------------------------- the browser
@pytest.fixture(scope="module")
def chromium():
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser") if shutil.which(n)), None)
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("CI run without chromium: .ci/run installs Debian's package (apt-get install chromium)")
        pytest.skip("no chromium on this machine (apt-get install chromium; .ci/run installs it in CI)")
    return exe


def _browser(exe: str, tmp: Path, *args: str, timeout: float = 60) -> str:
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
           "--allow-file-access-from-files", f"--user-data-dir={tmp / 'profile'}", "--virtual-time-budget=10000", *args]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


class _Dom(HTMLParser):
    """The parts of a dumped DOM the tests read: leaderboard rows, thumbnails, trial rows."""

    def __init__(self):
        super().__init__()
        self.ready = False
        self.methods: list[str] = []
        self.sorted: dict[str, str] = {}
        self.thumbs: list[dict] = []
        self.trials: list[dict] = []
        self._cell = None
        self.count = ""
        self._in_count = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "body" and a.get("data-ready") == "1":
            self.ready = True
        if tag == "tr" and "data-method" in a:
            self.methods.append(a["data-method"])
        if tag == "th" and "aria-sort" in a:
            self.sorted[a["data-key"]] = a["aria-sort"]
        if tag == "img" and "thumb" in a.get("class", ""):
            self.thumbs.append(a)
        if tag == "tr" and "trial" in (a.get("class") or "").split():
            self.trials.append(a)
        if tag == "span" and a.get("class") == "count":
            self._in_count = True

    def handle_data(self, data):
        if self._in_count:
            self.count += data

    def handle_endtag(self, tag):
        if tag == "span":
            self._in_count = False


def _dom(exe: str, tmp: Path, index: Path, state: str) -> _Dom:
    d = _Dom()
    d.feed(_browser(exe, tmp, "--dump-dom", index.resolve().as_uri() + state))
    assert d.ready, "the page's script did not finish (data-ready missing)"
    return d


def test_the_page_in_headless_chromium(site, chromium, tmp_path):
    index = site / "index.html"
    names = [m["method"] for m in page_data(index)["groups"][0]["methods"]]
    by_name = _dom(chromium, tmp_path, index, "#sort=method&dir=desc")  # the state in the URL is applied on load
    assert by_name.methods == sorted(names, reverse=True) and by_name.sorted == {"method": "descending"}
    # the thumbnails of trial 0: 2 methods x 4 views x (colour, depth), each loaded from disk
    assert len(by_name.thumbs) == 16 and all(t.get("data-loaded") == "1" for t in by_name.thumbs), by_name.thumbs[:2]
    assert all(not t["src"].startswith(("/", "file:", "http")) for t in by_name.thumbs)
    assert [t["data-trial"] for t in by_name.trials] == ["0", "1", "2", "3"] and by_name.count == "4 of 4 trials shown"
    drops = _dom(chromium, tmp_path, index, "#outcome=drop&method=random%2Bebm")
    assert drops.count == "0 of 4 trials shown" and all("hidden" in t["class"] for t in drops.trials)
    shot = tmp_path / "page.png"
    _browser(chromium, tmp_path, f"--screenshot={shot}", "--window-size=1280,1800", "--hide-scrollbars", index.resolve().as_uri())
    with Image.open(shot) as im:
        px = np.asarray(im.convert("RGB"))
    assert px.shape[:2] == (1800, 1280)
    colours = {tuple(c) for c in px[::4, ::4].reshape(-1, 3)}
    assert len(colours) > 500  # text, plots and thumbnails, not a blank page
    assert (np.abs(px.astype(int) - [0xcd, 0xec, 0xcd]).sum(axis=2) < 6).sum() > 500  # the green success cells


class _DevTools:
    """A page in headless Chromium driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``: JSON
    messages ended by NUL, Chromium reading fd 3 and writing fd 4): real mouse clicks, then the DOM read back."""

    def __init__(self, exe: str, tmp: Path, url: str, timeout: float = 60):
        self.timeout = timeout
        to_chrome_r, self._w = os.pipe()
        self._r, from_chrome_w = os.pipe()

        def fds() -> None:  # in the child, before exec: the pipe ends on the fd numbers Chromium expects
            os.dup2(to_chrome_r, 3)
            os.dup2(from_chrome_w, 4)

        self.proc = subprocess.Popen(
            [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
             "--remote-debugging-pipe", f"--user-data-dir={tmp / 'cdp-profile'}", "--window-size=1280,1800", "about:blank"],
            preexec_fn=fds, close_fds=False,  # fds 3 and 4 must survive into Chromium
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._id, self._buf = 0, b""
        target = self.call("Target.createTarget", url=url)["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        self.wait_for("document.body && document.body.getAttribute('data-ready') === '1'")

    def _read(self) -> dict:
        import select
        import time

        end = time.monotonic() + self.timeout
        while b"\0" not in self._buf:
            left = end - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                raise TimeoutError("chromium sent nothing over the DevTools pipe")
            chunk = os.read(self._r, 1 << 16)
            if not chunk:
                raise EOFError("chromium closed the DevTools pipe")
            self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def call(self, method: str, session: bool = False, **params) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        while True:
            reply = self._read()
            if reply.get("id") == self._id:
                assert "error" not in reply, reply
                return reply["result"]

    def js(self, expression: str):
        r = self.call("Runtime.evaluate", session=True, expression=expression, returnByValue=True, awaitPromise=True)
        assert "exceptionDetails" not in r, r["exceptionDetails"]
        return r["result"].get("value")

    def wait_for(self, condition: str) -> None:
        import time

        end = time.monotonic() + self.timeout
        while not self.js(f"Boolean({condition})"):
            assert time.monotonic() < end, f"never true in the page: {condition}"
            time.sleep(0.1)

    def click(self, selector: str) -> None:
        """A left click of the mouse at the middle of the element (scrolled into view first)."""
        box = self.js(f"(() => {{ const e = document.querySelector({json.dumps(selector)}); e.scrollIntoView({{block: 'center'}});"
                      " const r = e.getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; })()")
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", session=True, type=kind, x=box[0], y=box[1], button="left", clickCount=1)

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except (OSError, EOFError, TimeoutError):
            pass
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._w)
        os.close(self._r)


def test_clicks_sort_the_leaderboard_and_open_a_trial(site, chromium, tmp_path):
    """Real mouse clicks in headless Chromium: a column header sorts (again: the other way), the filters hide
    trials, a trial row opens its details."""
    page = _DevTools(chromium, tmp_path, (site / "index.html").resolve().as_uri())
    try:
        rows = "[...document.querySelectorAll('table.leaderboard tbody tr')].map(r => r.dataset.method)"
        names = [m["method"] for m in page_data(site / "index.html")["groups"][0]["methods"]]
        assert page.js("document.querySelector('table.leaderboard th[aria-sort]').dataset.key") == "sr"
        page.click('table.leaderboard th[data-key="method"]')
        assert page.js("document.querySelector('table.leaderboard th[aria-sort]').dataset.key") == "method"
        assert page.js(rows) == sorted(names) and "sort=method&dir=asc" in page.js("location.hash")
        page.click('table.leaderboard th[data-key="method"]')
        assert page.js(rows) == sorted(names, reverse=True)
        page.click('table.leaderboard th[data-key="ece"]')  # descending first; methods without an ECE last
        assert page.js(rows)[0] == "random+ebm"
        page.click('table.leaderboard th[data-key="seconds"]')
        secs = page.js("[...document.querySelectorAll('table.leaderboard tbody td[data-key=seconds]')].map(c => +c.textContent)")
        assert secs == sorted(secs, reverse=True) and len(secs) == 3
        shown = "document.querySelectorAll('table.trials tr.trial:not(.hidden)').length"
        assert page.js(shown) == 4
        page.click('input[type="checkbox"]')  # methods disagree: none of the 4 quick trials
        assert page.js(shown) == 0 and page.js("document.querySelector('.count').textContent") == "0 of 4 trials shown"
        page.click('input[type="checkbox"]')
        assert page.js(shown) == 4
        page.js("(() => { const s = document.querySelector('select[aria-label=\"outcome filter\"]'); s.value = 'success';"
                " s.dispatchEvent(new Event('change')); })()")
        assert page.js(shown) == 4 and "outcome=success" in page.js("location.hash")
        cell = "document.querySelector('table.pairs tr:nth-child(2) td:nth-child(3)').textContent"
        assert page.js(cell) == "+01.00"  # SR A1 - B2 on the paired trials, and p (the two methods tie: +0, p 1)
        page.js("(() => { const s = document.querySelector('select[aria-label=\"pair matrix\"]'); s.value = 'power';"
                " s.dispatchEvent(new Event('change')); })()")
        assert page.js("document.querySelector('table.pairs').dataset.mode") == "power"
        assert page.js(cell) == "-d .00"  # no discordant trial: nothing detectable
        opened = "document.querySelectorAll('table.trials tr.detail:not(.hidden) .run').length"
        assert page.js(opened) == 3  # trial 0 (it has thumbnails) is open: one card per method
        page.click('table.trials tr.trial[data-trial="2"]')
        assert page.js(opened) == 6 and "open=" in page.js("location.hash")
        page.click('table.trials tr.trial[data-trial="0"]')
        assert page.js(opened) == 3
    finally:
        page.close()


def test_the_disagree_filter_in_chromium(chromium, tmp_path):
    """On committed paper records (no thumbnails): 'methods disagree' keeps exactly the split trials."""
    out = tmp_path / "occ"
    build_site([ROOT / "results" / "occluded"], SiteConfig(out=out, thumbnails=0, plots=False, progress=False))
    data = page_data(out / "index.html")["groups"][0]
    split = [str(row["trial"]) for row in data["trials"] if row["disagree"]]
    d = _dom(chromium, tmp_path, out / "index.html", "#disagree=1")
    shown = [t["data-trial"] for t in d.trials if "hidden" not in t["class"].split()]
    assert shown == split and d.count == f"{len(split)} of {len(data['trials'])} trials shown"
    assert len(d.methods) == len(data["methods"]) == 7 and d.thumbs == []


# ------------------------------------------------------------------------------------------------- views kept at run time
@pytest.fixture(scope="module")
def kept(tmp_path_factory):
    """`bench run --keep-views` of quick trial 0 of random+antipodal (in this process), and the site of its results."""
    from benchmarks import runner

    res = tmp_path_factory.mktemp("kept")
    rc = runner.main(["--protocol", "quick", "--methods", DRAWN[0], "--out", str(res), "--limit", "1", "--workers", "0",
                      "--keep-views", "--no-progress", "--no-table"])
    assert rc == 0
    out = tmp_path_factory.mktemp("kept_site")
    build_site([res], SiteConfig(out=out, plots=False, progress=False))
    return res, out


def test_views_kept_at_run_time_are_what_a_re_render_draws(site, kept, monkeypatch):
    """The worker's drawing of the trial it ran (in this process) is the re-render's (in a spawned worker), byte for
    byte (same host, same episode), its record is the re-run's, and the record file holds nothing of the drawing."""
    res, out = kept
    (rec,) = read_jsonl(res / "quick.jsonl")
    assert not any(k.startswith("_") for k in rec)  # the drawing went to quick.views/, not into the record
    stem = file_stem(DRAWN[0])
    saved = json.loads((res / "quick.views" / "0" / f"{stem}.json").read_text())
    rerun = page_data(site / "index.html")["groups"][0]["renders"]["0"][DRAWN[0]]
    assert {k: rec.get(k) for k in rerun["rerun"]} == rerun["rerun"]  # the same episode as a worker without views
    assert saved["host"] == "run" and saved["differences"] == [] and saved["cap"] == rerun["cap"]
    assert [v["label"] for v in saved["views"]] == [v["label"] for v in rerun["views"]]
    for mine, theirs in zip(saved["views"], rerun["views"]):
        for kind in ("rgb", "depth"):
            assert (res / "quick.views" / "0" / mine[kind]).read_bytes() == (site / theirs[kind]).read_bytes()
    (g,) = page_data(out / "index.html")["groups"]
    entry = g["renders"]["0"][DRAWN[0]]
    assert entry["host"] == "run" and all((out / v[k]).is_file() for v in entry["views"] for k in ("rgb", "depth"))
    assert any("drawn at run time" in n for n in g["notes"])
    # a build asked to re-render the trial shows the kept drawing and runs nothing (no trial worker is made)
    from benchmarks.site import thumbnails

    def no_worker(*_):
        raise AssertionError("a kept trial was re-run")

    monkeypatch.setattr(thumbnails, "_worker", no_worker)
    build_site([res], SiteConfig(out=out, trials=[0], plots=False, progress=False))
    assert page_data(out / "index.html")["groups"][0]["renders"]["0"][DRAWN[0]]["host"] == "run"


def test_a_kept_drawing_of_another_record_is_not_shown(kept, tmp_path):
    res, _ = kept
    other = tmp_path / "res"
    shutil.copytree(res, other)
    path = other / "quick.jsonl"
    path.write_text("".join(json.dumps({**r, "views": [1, 2]}) + "\n" for r in read_jsonl(path)))  # run again since
    out = tmp_path / "site"
    build_site([other], SiteConfig(out=out, plots=False, progress=False))
    assert page_data(out / "index.html")["groups"][0]["renders"] == {}


def test_kept_views_in_headless_chromium(kept, chromium, tmp_path):
    _, out = kept
    dom = _browser(chromium, tmp_path, "--dump-dom", (out / "index.html").resolve().as_uri())
    d = _Dom()
    d.feed(dom)
    assert d.ready and len(d.thumbs) >= 6 and all(t.get("data-loaded") == "1" for t in d.thumbs)
    assert "Drawn at run time from the recorded episode" in dom
