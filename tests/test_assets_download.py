"""The YCB downloader against a loopback HTTP server (127.0.0.1 only) serving the shared copy."""
from __future__ import annotations

import os
import re
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from activegrasp_env import assets

YCB_DIR = os.environ.get("ACTIVEGRASP_YCB_DIR")
needs_ycb = pytest.mark.skipif(not YCB_DIR or not Path(YCB_DIR).is_dir(),
                               reason="ACTIVEGRASP_YCB_DIR is not set (CI sets it to the shared YCB copy)")


class _Handler(BaseHTTPRequestHandler):
    """Serves files of `server.root`, honours `Range: bytes=N-`, can corrupt chosen files."""

    def log_message(self, *args):  # keep test output clean
        pass

    def do_GET(self):
        srv = self.server
        rel = unquote(urlparse(self.path).path).lstrip("/")
        path = (srv.root / rel).resolve()
        with srv.lock:
            srv.requests.append((rel, self.headers.get("Range")))
        if srv.root not in path.parents or not path.is_file():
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


@pytest.fixture
def server():
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    srv.root = Path(YCB_DIR).resolve() if YCB_DIR else Path(".").resolve()
    srv.requests = []
    srv.corrupt = {}
    srv.ranges = True
    srv.lock = threading.Lock()
    t = threading.Thread(target=srv.serve_forever, daemon=True)
    t.start()
    srv.url = f"http://127.0.0.1:{srv.server_address[1]}"
    yield srv
    srv.shutdown()
    srv.server_close()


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
    assert assets.file_url(up, "ycb_mass.json", "upstream") == f"{up}/ycb_mass.json"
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


@needs_ycb
def test_unreachable_server_fails_cleanly(tmp_path, capsys):
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    port = srv.server_address[1]
    srv.server_close()  # nothing listens on this loopback port now
    rc = assets.main(["download", "ycb", "--dir", str(tmp_path), "--base-url", f"http://127.0.0.1:{port}",
                      "--only", "plum", "--quiet", "--timeout", "5"])
    assert rc == 1
    assert "FAILED plum.urdf" in capsys.readouterr().err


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
