"""The YCB downloader against a loopback HTTP server (127.0.0.1 only).

The server serves either the shared YCB copy itself (the flat layout) or a temporary tree laid out like the
upstream repository (``LICENSE``, ``scripts/ycb_mass.json``, ``ycb/...``), of synthetic files or of links
to the real copy.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import os
import re
import socket
import threading
import urllib.error
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from activegrasp_env import assets

YCB_DIR = os.environ.get("ACTIVEGRASP_YCB_DIR")
needs_ycb = pytest.mark.skipif(not YCB_DIR or not Path(YCB_DIR).is_dir(),
                               reason="ACTIVEGRASP_YCB_DIR is not set (CI sets it to the shared YCB copy)")


class _Handler(BaseHTTPRequestHandler):
    """Serves files of `server.root` (symlinks followed), honours `Range: bytes=N-`, can corrupt chosen files."""

    def log_message(self, *args):  # keep test output clean
        pass

    def do_GET(self):
        srv = self.server
        rel = unquote(urlparse(self.path).path).lstrip("/")
        path = srv.root / rel
        with srv.lock:
            srv.requests.append((rel, self.headers.get("Range")))
        if not rel or ".." in Path(rel).parts or not path.is_file():
            self.send_error(404)
            return
        data = path.read_bytes()
        with srv.lock:
            if srv.corrupt.get(rel, 0) > 0:
                srv.corrupt[rel] -= 1
                data = bytes(b ^ 0xFF for b in data[:64]) + data[64:]
        start = 0
        rng = self.headers.get("Range")
        if rng and srv.ranges:
            m = re.fullmatch(r"bytes=(\d+)-", rng.strip())
            start = int(m.group(1)) if m else 0
            if start >= len(data):
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{len(data)}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        body = data[start:]
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)


@contextlib.contextmanager
def _serving(root: Path):
    """A threaded loopback HTTP server (127.0.0.1, ephemeral port) over `root`, shut down on exit."""
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    srv.daemon_threads = True
    srv.root = Path(root).resolve()
    srv.requests = []
    srv.corrupt = {}
    srv.ranges = True
    srv.lock = threading.Lock()
    t = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    t.start()
    srv.url = f"http://127.0.0.1:{srv.server_address[1]}"
    try:
        yield srv
    finally:
        srv.shutdown()
        srv.server_close()
        t.join(timeout=5)


@pytest.fixture
def server():
    """The loopback server over the shared YCB copy (flat layout)."""
    with _serving(Path(YCB_DIR) if YCB_DIR else Path(".")) as srv:
        yield srv


def _closed_port() -> int:
    """A loopback port that nothing listens on (bound once to get it, then closed)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _upstream_tree(root: Path, files: dict[str, Path | bytes]) -> Path:
    """Lay out manifest files {manifest path: content or source file} in `root` like the upstream repo.

    Bytes are written; a source path is linked to (copied where symlinks are not allowed).
    """
    for rel, src in files.items():
        dest = root / assets.upstream_path(rel)
        dest.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(src, bytes):
            dest.write_bytes(src)
        else:
            try:
                dest.symlink_to(Path(src).resolve())
            except OSError:
                dest.write_bytes(Path(src).read_bytes())
    return root


SYNTHETIC = {
    "LICENSE": b"MIT License (synthetic)\n",
    "ycb_mass.json": b'{"alpha": 0.1, "beta": 0.2}\n',
    "alpha.urdf": b"<robot name='alpha'/>\n",
    "alpha/textured.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n" * 50,
    "alpha/texture map.png": bytes(range(256)) * 8,  # a space: checks URL quoting
    "beta.urdf": b"<robot name='beta'/>\n",
    "beta/textured.obj": b"v 0 0 1\n" * 100,
}
"""Small synthetic object files, by manifest path: two objects plus the two root-level files."""


@pytest.fixture
def synthetic(tmp_path, monkeypatch):
    """A synthetic manifest (made the shipped one) and a loopback server over its upstream-layout tree."""
    manifest = tmp_path / "manifest.sha256"
    manifest.write_text("".join(f"{hashlib.sha256(b).hexdigest()}  ./{rel}\n" for rel, b in SYNTHETIC.items()))
    monkeypatch.setattr(assets, "MANIFEST_PATH", manifest)
    with _serving(_upstream_tree(tmp_path / "upstream", SYNTHETIC)) as srv:
        srv.manifest = assets.read_manifest(manifest)
        yield srv


def test_manifest_shipped_and_parsed():
    m = assets.read_manifest()
    names = assets.manifest_object_names(m)
    assert len(names) == 30 and "banana" in names
    assert "ycb_mass.json" in m and all(len(h) == 64 for h in m.values())
    sel = assets.select_files(m, ["banana"])
    assert set(sel) == {"LICENSE", "ycb_mass.json", "banana.urdf"} | {r for r in m if r.startswith("banana/")}
    with pytest.raises(ValueError, match="valid"):
        assets.select_files(m, ["no_such_object"])


def test_url_layouts():
    assert assets.file_url("http://h/x/", "banana/textured.obj") == "http://h/x/banana/textured.obj"
    up = assets.DEFAULT_BASE_URL
    assert assets.file_url(up, "banana/textured.obj", "upstream") == f"{up}/ycb/banana/textured.obj"
    assert assets.file_url(up, "ycb_mass.json", "upstream") == f"{up}/scripts/ycb_mass.json"
    assert assets.file_url(up, "LICENSE", "upstream") == f"{up}/LICENSE"
    assert assets.file_url(up, "banana.urdf", "upstream") == f"{up}/ycb/banana.urdf"
    assert assets.file_url("http://h", "a b/c.png") == "http://h/a%20b/c.png"
    with pytest.raises(ValueError, match="layout"):
        assets.file_url(up, "LICENSE", "sideways")
    # every other manifest path of the shipped manifest is an object file, under ycb/
    m = assets.read_manifest()
    assert sum(not assets.upstream_path(r).startswith("ycb/") for r in m) == 2 and len(m) == 220
    assert assets.UPSTREAM_COMMIT in up and "elpis-lab/YCB_Dataset" in up


@needs_ycb
def test_download_subset_and_verify(server, tmp_path, capsys):
    d = tmp_path / "ycb"
    rc = assets.main(["download", "ycb", "--dir", str(d), "--base-url", server.url, "--only", "banana",
                      "--only", "strawberry", "--quiet"])
    assert rc == 0
    files = assets.select_files(assets.read_manifest(), ["banana", "strawberry"])
    missing, bad = assets.verify_dir(d, files)
    assert not missing and not bad
    assert not list(d.rglob("*.part"))
    assert assets.main(["verify", "ycb", "--dir", str(d), "--only", "banana"]) == 0
    # second run: everything present with the right hash -> nothing fetched
    n = len(server.requests)
    report = assets.download(d, base_url=server.url, only=["banana", "strawberry"], progress=False)
    assert report.ok and len(report.skipped) == len(files) and not report.fetched
    assert len(server.requests) == n
    # verify of the full set reports what is missing, with the fix
    assert assets.main(["verify", "ycb", "--dir", str(d)]) == 1
    err = capsys.readouterr().err
    assert "MISSING  mug.urdf" in err and "python -m activegrasp_env.assets download ycb --dir" in err


@needs_ycb
def test_corrupted_once_is_refetched(server, tmp_path):
    server.corrupt["banana/textured.obj"] = 1
    report = assets.download(tmp_path, base_url=server.url, only=["banana"], progress=False)
    assert report.ok, report.failed
    assert report.refetched == ["banana/textured.obj"]
    assert assets.sha256_file(tmp_path / "banana/textured.obj") == assets.read_manifest()["banana/textured.obj"]


@needs_ycb
def test_always_corrupt_is_reported(server, tmp_path, capsys):
    server.corrupt["banana/textured.mtl"] = 99
    rc = assets.main(["download", "ycb", "--dir", str(tmp_path), "--base-url", server.url, "--only", "banana",
                      "--quiet"])
    assert rc != 0
    err = capsys.readouterr().err
    assert "FAILED banana/textured.mtl" in err and "sha256 mismatch" in err
    assert not (tmp_path / "banana/textured.mtl").exists()  # a bad file is never put in place
    assert (tmp_path / "banana/textured.obj").is_file()


@needs_ycb
def test_wrong_existing_file_is_replaced(server, tmp_path):
    (tmp_path / "banana").mkdir(parents=True)
    (tmp_path / "banana/texture_map.png").write_bytes(b"not a png")
    report = assets.download(tmp_path, base_url=server.url, only=["banana"], progress=False)
    assert report.ok and "banana/texture_map.png" in report.fetched


@needs_ycb
def test_partial_file_is_resumed(server, tmp_path):
    rel = "banana/textured.obj"
    src = (Path(YCB_DIR) / rel).read_bytes()
    (tmp_path / "banana").mkdir(parents=True)
    half = len(src) // 2
    (tmp_path / (rel + ".part")).write_bytes(src[:half])
    report = assets.download(tmp_path, base_url=server.url, only=["banana"], progress=False)
    assert report.ok and rel in report.fetched
    assert (tmp_path / rel).read_bytes() == src
    assert (rel, f"bytes={half}-") in server.requests


@needs_ycb
def test_resume_without_range_support_restarts(server, tmp_path):
    server.ranges = False
    rel = "banana/textured.mtl"
    src = (Path(YCB_DIR) / rel).read_bytes()
    (tmp_path / "banana").mkdir(parents=True)
    (tmp_path / (rel + ".part")).write_bytes(src[:10])
    report = assets.download(tmp_path, base_url=server.url, only=["banana"], progress=False)
    assert report.ok and (tmp_path / rel).read_bytes() == src


def test_upstream_layout_download(synthetic, tmp_path, capsys):
    """The default source's layout: LICENSE at the root, scripts/ycb_mass.json, objects under ycb/."""
    d = tmp_path / "out"
    rc = assets.main(["download", "ycb", "--dir", str(d), "--base-url", synthetic.url, "--layout", "upstream",
                      "--quiet"])
    assert rc == 0, capsys.readouterr().err
    assert assets.verify_dir(d, synthetic.manifest) == ([], [])
    asked = {rel for rel, _ in synthetic.requests}
    assert asked == {"LICENSE", "scripts/ycb_mass.json", "ycb/alpha.urdf", "ycb/alpha/textured.obj",
                     "ycb/alpha/texture map.png", "ycb/beta.urdf", "ycb/beta/textured.obj"}
    assert (d / "ycb_mass.json").read_bytes() == SYNTHETIC["ycb_mass.json"]  # stored at the manifest path
    assert not list(d.rglob("*.part"))


def test_upstream_layout_is_the_default_source(synthetic, tmp_path, monkeypatch):
    """With no --base-url and no env var, the built-in URL is used in the upstream layout."""
    monkeypatch.delenv(assets.BASE_URL_ENV, raising=False)
    monkeypatch.setattr(assets, "DEFAULT_BASE_URL", synthetic.url + "/")
    report = assets.download(tmp_path, only=["beta"], progress=False)
    assert report.ok, report.failed
    assert sorted(report.fetched) == ["LICENSE", "beta.urdf", "beta/textured.obj", "ycb_mass.json"]


def test_http_404_is_listed_per_file(synthetic, tmp_path, capsys):
    """A reachable server that lacks files (here: the flat layout asked of an upstream tree) -> one line each."""
    rc = assets.main(["download", "ycb", "--dir", str(tmp_path), "--base-url", synthetic.url, "--quiet"])
    assert rc == 1
    err = capsys.readouterr().err
    failed = [line for line in err.splitlines() if line.startswith("FAILED ")]
    assert len(failed) == len(SYNTHETIC) - 1  # all but LICENSE, which is at the root in both layouts
    assert all("HTTPError: HTTP Error 404" in line for line in failed)
    assert "cannot reach" not in err
    assert (tmp_path / "LICENSE").is_file()


def test_unreachable_server_said_once(tmp_path, capsys):
    """Connection refused on every file of the full shipped set: one message with the hint, not 220 lines."""
    rc = assets.main(["download", "ycb", "--dir", str(tmp_path), "--base-url", f"http://127.0.0.1:{_closed_port()}",
                      "--quiet", "--timeout", "5"])
    assert rc == 1
    out, err = capsys.readouterr()
    assert err.count("cannot reach the YCB server") == 1
    assert "--base-url" in err and assets.BASE_URL_ENV in err and assets.YCB_DIR_ENV in err
    assert "FAILED" not in err and len(err.splitlines()) < 10
    assert "220 not fetched (server unreachable)" in out
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]


def test_timeouts_stop_the_download(tmp_path):
    """Timeouts (a listener that never answers) stop the download after NETWORK_GIVE_UP files in a row."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as mute:
        mute.bind(("127.0.0.1", 0))
        mute.listen(64)  # connections complete in the kernel, but nothing ever answers
        url = f"http://127.0.0.1:{mute.getsockname()[1]}"
        report = assets.download(tmp_path, base_url=url, only=["banana"], timeout=0.2, progress=False)
    assert report.network_error is not None and "timed out" in report.network_error
    assert not report.failed and not report.fetched
    assert len(report.unfetched) == len(assets.select_files(assets.read_manifest(), ["banana"]))


def test_network_failures_stop_only_when_in_a_row(synthetic, tmp_path, monkeypatch):
    """An HTTP answer between network failures resets the count; the failures are then listed per file."""
    script = iter(["network", "network", "failed", "network", "network", "fetched", "network", "network"])
    monkeypatch.setattr(assets, "_fetch_verified", lambda url, *a, **k: (next(script), f"error at {url}"))
    report = assets.download(tmp_path, base_url=synthetic.url, progress=False, manifest={
        **synthetic.manifest, "gamma.urdf": "0" * 64})  # 8 files, one per scripted outcome
    assert report.network_error is None and not report.unfetched
    assert len(report.failed) == 7 and len(report.fetched) == 1


def test_progress_bar_counts_bytes(synthetic, tmp_path, monkeypatch):
    """The bar is in bytes; its total grows from Content-Length and ends equal to the bytes fetched."""
    import tqdm

    bars = []

    class Recorder(tqdm.tqdm):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **{**kwargs, "file": io.StringIO()})
            self.kwargs = kwargs
            bars.append(self)

    monkeypatch.setattr(tqdm, "tqdm", Recorder)
    report = assets.download(tmp_path, base_url=synthetic.url, layout="upstream", progress=True)
    assert report.ok
    (bar,) = bars
    assert bar.kwargs["unit"] == "B" and bar.kwargs["unit_scale"] is True
    assert bar.n == bar.total == sum(len(b) for b in SYNTHETIC.values())


def test_is_network_error():
    assert assets.is_network_error(urllib.error.URLError(ConnectionRefusedError(111, "refused")))
    assert assets.is_network_error(urllib.error.URLError(socket.gaierror(-2, "Name or service not known")))
    assert assets.is_network_error(urllib.error.URLError(TimeoutError("timed out")))
    assert assets.is_network_error(TimeoutError("timed out"))
    assert assets.is_network_error(ConnectionResetError(104, "reset"))
    assert assets.is_network_error(OSError(101, "Network is unreachable"))
    assert not assets.is_network_error(urllib.error.HTTPError("http://h/x", 404, "Not Found", {}, None))
    assert not assets.is_network_error(urllib.error.URLError("unknown url type: ftp"))
    assert not assets.is_network_error(OSError(28, "No space left on device"))


@needs_ycb
def test_env_base_url(server, tmp_path, monkeypatch):
    monkeypatch.setenv(assets.BASE_URL_ENV, server.url)
    report = assets.download(tmp_path, only=["plum"], progress=False)
    assert report.ok and (tmp_path / "plum.urdf").is_file()


@pytest.mark.slow
@needs_ycb
def test_full_download(server, tmp_path):
    rc = assets.main(["download", "ycb", "--dir", str(tmp_path), "--base-url", server.url, "--quiet"])
    assert rc == 0
    missing, bad = assets.verify_dir(tmp_path)
    assert not missing and not bad
    assert assets.main(["verify", "ycb", "--dir", str(tmp_path)]) == 0


def test_real_files_in_upstream_layout(ycb_dir, tmp_path, monkeypatch, capsys):
    """The real YCB files, laid out like the upstream repository, through the default source with the
    shipped manifest: every sha256 checks out."""
    manifest = assets.read_manifest()
    only = ["banana", "mug", "strawberry"]
    files = assets.select_files(manifest, only)
    tree = _upstream_tree(tmp_path / "upstream", {rel: Path(ycb_dir) / rel for rel in files})
    monkeypatch.delenv(assets.BASE_URL_ENV, raising=False)
    d = tmp_path / "out"
    with _serving(tree) as srv:
        monkeypatch.setattr(assets, "DEFAULT_BASE_URL", srv.url)
        argv = ["download", "ycb", "--dir", str(d), "--quiet"] + [a for n in only for a in ("--only", n)]
        rc = assets.main(argv)
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert f"{len(files)} fetched" in out
    assert ("scripts/ycb_mass.json", None) in srv.requests and ("LICENSE", None) in srv.requests
    assert assets.verify_dir(d, files) == ([], [])
    assert assets.main(["verify", "ycb", "--dir", str(d)] + argv[5:]) == 0
