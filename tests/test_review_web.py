"""`clothcli review --web` over real HTTP: the token gate, committed verdicts, undo, other writers, pictures.

A real uvicorn server on 127.0.0.1 (a free port) over a real catalog and HDF5 recordings; the browser test
(`test_review_browser.py`) drives the page itself.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
from review_fixtures import SESSION_ID, build_dataset
from web_client import CLOTHCLI, ReviewClient, request

from clothcli.cli.app import run
from clothcli.store.catalog import Catalog
from clothcli.web.app import ReviewSite
from clothcli.web.render import CACHE_DIR
from clothcli.web.server import ReviewServer

N_ITERATIONS = 12


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ReviewServer, Path, list[int]]]:
    root = tmp_path_factory.mktemp("web") / "data"
    ids = build_dataset(root, n=N_ITERATIONS)
    server = ReviewServer(ReviewSite(root, ids, "tester", "test queue", per_page=4, jobs=1)).start_thread()
    yield server, root, ids
    server.stop()


@pytest.fixture()
def client(served: tuple[ReviewServer, Path, list[int]]) -> ReviewClient:
    return ReviewClient(served[0].base_url, served[0].token)


def _n_reviews(root: Path) -> int:
    with Catalog.open(root, create=False) as catalog:
        return catalog.conn.execute("SELECT COUNT(*) FROM reviews").fetchone()[0]


def _history(root: Path, iteration_id: int) -> list[dict]:
    with Catalog.open(root, create=False) as catalog:
        return catalog.review_history(iteration_id)


def test_a_wrong_or_missing_token_gets_403_and_nothing_is_written(served) -> None:
    server, root, ids = served
    base, token = server.base_url, server.token
    before = _n_reviews(root)
    for path in ("/", "/api/page", f"/thumb/{ids[0]}", f"/sheet/{ids[0]}", f"/api/iteration/{ids[0]}",
                 "/static/app.js", "/api/changes?since=0"):
        for suffix in ("", "?token=wrong", f"?token={token[:-1]}"):
            reply = request(base + path + (suffix if "?" not in path else suffix.replace("?", "&")))
            assert reply.status == 403, (path, suffix, reply.status)
            assert reply.headers["x-frame-options"] == "DENY"
    body = {"ids": [ids[0]], "verdict": "invalid"}
    json_type = {"Content-Type": "application/json"}
    attempts = [
        request(f"{base}/api/verdict", "POST", body, json_type),  # no token
        request(f"{base}/api/verdict", "POST", body, {**json_type, "X-Clothcli-Token": "nope"}),  # a wrong one
        request(f"{base}/api/verdict?token={token}", "POST", body, json_type),  # in the URL only: a link or a form
        # what a form on another page can send: a simple content type, no custom header
        request(f"{base}/api/verdict?token={token}", "POST", headers={"Content-Type": "text/plain"},
                raw=b'{"ids": [1], "verdict": "invalid"}'),
        request(f"{base}/api/verdict", "POST", headers={"Content-Type": "application/x-www-form-urlencoded",
                                                        "X-Clothcli-Token": token}, raw=b"ids=1&verdict=invalid"),
        request(f"{base}/api/undo", "POST", {"undo": [[ids[0], 1]]}, json_type),
    ]
    assert [a.status for a in attempts] == [403] * len(attempts)
    assert _n_reviews(root) == before
    assert not (root / CACHE_DIR).exists() or not any((root / CACHE_DIR).iterdir())  # no picture drawn for them


def test_the_page_and_its_assets_need_the_token_and_get_it(client: ReviewClient) -> None:
    page = client.get("/")
    assert page.status == 200 and b"clothcli" in page.body
    assert f"/static/app.js?token={client.token}".encode() in page.body
    assert page.headers["referrer-policy"] == "no-referrer"
    assert "frame-ancestors 'none'" in page.headers["content-security-policy"]
    assert client.get("/static/app.js").status == 200 and client.get("/static/app.css").status == 200
    assert "access-control-allow-origin" not in page.headers


def test_pages_of_the_fixed_queue(client: ReviewClient, served) -> None:
    _server, _root, ids = served
    first = client.get("/api/page?page=0").json()
    assert (first["pages"], first["total"], first["per_page"]) == (3, N_ITERATIONS, 4)
    assert [it["id"] for it in first["items"]] == ids[:4]
    last = client.get("/api/page?page=2").json()
    assert [it["id"] for it in last["items"]] == ids[8:]
    assert client.get("/api/page?page=99").json()["page"] == 2  # clamped, never an empty grid
    item = first["items"][0]
    assert item["ref"] == f"{SESSION_ID}/0" and item["contact"] is True and item["garment"] == 42


def test_a_verdict_is_a_committed_person_review_with_author_and_note(client: ReviewClient, served) -> None:
    _server, root, ids = served
    answer = client.verdict([ids[1]], "invalid", notes={ids[1]: "gel smudged"})
    # the answer comes after the commit: another connection already reads it
    (review,) = _history(root, ids[1])
    assert answer["review_ids"] == {str(ids[1]): review["id"]}
    assert (review["verdict"], review["source"], review["author"], review["note"]) == (
        "invalid", "person", "tester", "gel smudged")
    assert answer["items"][0]["verdict"] == "invalid" and answer["items"][0]["review"]["author"] == "tester"
    # the terminal review shows it in the history, with author and time
    out = subprocess.run([*CLOTHCLI, "--data", str(root), "review", "--all", "--no-images",
                          "--session", SESSION_ID], input="s\nq\n", capture_output=True, text=True, timeout=120,
                         env={**os.environ, "COLUMNS": "200"})
    assert out.returncode == 0, out.stderr
    line = next(x for x in out.stdout.splitlines() if f"#{review['id']} invalid by tester (person)" in x)
    assert review["created_at"] in line and "gel smudged" in line


def test_several_verdicts_in_one_post_are_one_transaction(client: ReviewClient, served) -> None:
    _server, root, ids = served
    before = _n_reviews(root)
    bad = client.post("/api/verdict", {"ids": [ids[2], 999_999], "verdict": "valid"})
    assert bad.status == 422 and "not in this review's queue" in bad.json()["error"]
    assert client.post("/api/verdict", {"ids": [ids[2]], "verdict": "maybe"}).status == 422
    assert _n_reviews(root) == before
    answer = client.verdict([ids[2], ids[3]], "valid")
    assert {it["verdict"] for it in answer["items"]} == {"valid"} and _n_reviews(root) == before + 2


def test_undo_restores_the_state_before_and_never_overrides_another_reviewer(client: ReviewClient, served) -> None:
    _server, root, ids = served
    a, b = ids[4], ids[5]
    first = client.verdict([a], "invalid")["review_ids"][str(a)]
    undone = client.post("/api/undo", {"undo": [[a, first]]}).json()
    assert undone["undone"] == [a] and undone["conflicts"] == []
    assert undone["items"][0]["verdict"] is None  # unreviewed again: the automatic verdict counts
    assert [r["verdict"] for r in _history(root, a)] == ["invalid", "withdrawn"]
    with Catalog.open(root, create=False) as catalog:
        assert catalog.iteration(a).review_state == "unreviewed"
    # an earlier verdict comes back as it was
    client.verdict([a], "valid")
    second = client.verdict([a], "invalid")["review_ids"][str(a)]
    client.post("/api/undo", {"undo": [[a, second]]})
    assert _history(root, a)[-1]["verdict"] == "valid"
    # someone else decided since: the undo leaves their verdict alone
    mine = client.verdict([b], "invalid")["review_ids"][str(b)]
    assert run(["--data", str(root), "review", "--set", "valid", str(b), "--author", "bo"]) == 0
    refused = client.post("/api/undo", {"undo": [[b, mine]]}).json()
    assert refused["conflicts"] == [b] and refused["undone"] == []
    assert _history(root, b)[-1]["author"] == "bo" and refused["items"][0]["verdict"] == "valid"


def test_the_page_sees_a_terminal_review_through_changes(client: ReviewClient, served) -> None:
    _server, root, ids = served
    since = client.get("/api/page?page=0").json()["last_review_id"]
    assert client.get(f"/api/changes?since={since}").json()["items"] == []
    assert run(["--data", str(root), "review", "--set", "invalid", str(ids[6]), "--author", "cli"]) == 0
    changes = client.get(f"/api/changes?since={since}").json()
    seen = [(it["id"], it["verdict"], it["review"]["author"]) for it in changes["items"]]
    assert seen == [(ids[6], "invalid", "cli")]
    assert changes["last_review_id"] > since and changes["counts"]["invalid"] >= 1


def test_two_tabs_and_a_terminal_at_once_lose_no_verdict(client: ReviewClient, served) -> None:
    _server, root, ids = served
    before, rounds = _n_reviews(root), 15
    targets = ids[7:10]
    terminal = subprocess.Popen(
        [sys.executable, "-c",
         "import sys; from clothcli.store.catalog import Catalog\n"
         "c = Catalog.open(sys.argv[1], create=False)\n"
         f"for k in range({rounds}): c.add_review({targets[0]}, 'valid' if k % 2 else 'invalid', author='term')",
         str(root)])
    errors: list[str] = []

    def tab(verdict: str) -> None:
        for k in range(rounds):
            reply = client.post("/api/verdict", {"ids": [targets[1 + k % 2]], "verdict": verdict})
            if reply.status != 200:
                errors.append(reply.body.decode())

    threads = [threading.Thread(target=tab, args=(v,)) for v in ("valid", "invalid")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert terminal.wait(120) == 0 and not errors
    assert _n_reviews(root) == before + 3 * rounds


def test_thumbnails_are_drawn_once_and_cached_under_the_dataset_root(client: ReviewClient, served) -> None:
    _server, root, ids = served
    replies: list = []
    threads = [threading.Thread(target=lambda: replies.append(client.get(f"/thumb/{ids[10]}"))) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert [r.status for r in replies] == [200] * 4 and len({r.body for r in replies}) == 1
    assert replies[0].headers["content-type"] == "image/jpeg"
    image = cv2.imdecode(np.frombuffer(replies[0].body, np.uint8), cv2.IMREAD_COLOR)
    assert image.shape[1] == 384 and image.std() > 5
    cached = sorted((root / CACHE_DIR).glob("thumb-*.jpg"))
    assert cached and not list((root / CACHE_DIR).glob(".*"))  # no temporary file left
    mtimes = {p: p.stat().st_mtime_ns for p in cached}
    assert client.get(f"/thumb/{ids[10]}").body == replies[0].body
    assert {p: p.stat().st_mtime_ns for p in cached} == mtimes  # served from the cache, not drawn again
    sheet = client.get(f"/sheet/{ids[10]}")
    assert sheet.status == 200 and sheet.body[:8] == b"\x89PNG\r\n\x1a\n"
    details = client.get(f"/api/iteration/{ids[10]}").json()
    assert ("catalog id", str(ids[10])) in [tuple(a) for a in details["attributes"]]


def test_picture_routes_take_catalog_ids_only(client: ReviewClient, served) -> None:
    _server, root, ids = served
    for path in ("/thumb/..%2F..%2Fcatalog.sqlite", "/thumb/abc", "/sheet/%2Fetc%2Fpasswd",
                 "/static/..%2F..%2Fpyproject.toml", "/static/index.html.bak", "/catalog.sqlite"):
        assert client.get(path).status == 404, path
    missing = client.get("/thumb/999999")
    assert missing.status == 422 and "no iteration" in missing.json()["error"]
    damaged = root / "recordings" / "g0042" / SESSION_ID / "iter_0011.h5"
    damaged.write_bytes(b"not hdf5")
    reply = client.get(f"/thumb/{ids[11]}")
    assert reply.status == 422 and "not a readable HDF5 file" in reply.json()["error"]


def test_the_command_prints_the_token_url_warns_off_loopback_and_stops_on_ctrl_c(tmp_path: Path) -> None:
    root = tmp_path / "data"
    build_dataset(root, n=2)
    proc = subprocess.Popen([*CLOTHCLI, "--data", str(root), "review", "--web", "--port", "0", "--host", "0.0.0.0",
                             "--jobs", "1", "--all"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "COLUMNS": "300"})
    try:
        url = ""
        deadline = time.monotonic() + 60
        while not url and time.monotonic() < deadline:
            line = proc.stdout.readline()
            url = next((w for w in line.split() if w.startswith("http://")), "")
        assert url.startswith("http://127.0.0.1:") and "?token=" in url
        base, token = url.split("/?token=")
        assert len(token) >= 32
        assert request(url).status == 200 and request(base + "/").status == 403
        assert ReviewClient(base, token).verdict([1], "valid")["items"][0]["verdict"] == "valid"
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    assert "warning: --host 0.0.0.0" in err
    assert "review page stopped; 1 review(s)" in out
    with Catalog.open(root, create=False) as catalog:
        assert catalog.iteration(1).review_verdict == "valid"


def test_web_excludes_the_other_modes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    build_dataset(tmp_path, n=1)
    assert run(["--data", str(tmp_path), "review", "--web", "--export", str(tmp_path / "x")]) != 0
    assert "--export and --web exclude each other" in capsys.readouterr().err
    assert run(["--data", str(tmp_path), "review", "--jobs", "2"]) != 0
    assert "--jobs applies to --web and --export" in capsys.readouterr().err


def test_a_thumbnail_from_the_stored_max_contact_frame_is_the_one_from_all_frames(tmp_path: Path) -> None:
    """Decoding only the frames shown (collection stored the max-contact index) draws the same picture."""
    from factories import make_record

    from clothcli.perception.contact import judge_contact
    from clothcli.store.recording import write_iteration
    from clothcli.viz.frames import thumbnail_rgb
    from clothcli.web.render import thumbnail_frames

    rec = make_record(n_frames=20, height=60, width=80)
    verdict = judge_contact(rec.frames_rgb, rec.background_rgb)
    plain = write_iteration(tmp_path / "plain.h5", rec)
    rec.attrs = {"max_contact_index": verdict.max_contact_index}
    stored = write_iteration(tmp_path / "stored.h5", rec)
    expected = thumbnail_rgb(rec.frames_rgb, rec.background_rgb, verdict.max_contact_index)
    for path in (plain, stored):
        frames, background, index = thumbnail_frames(str(path))
        assert index == verdict.max_contact_index
        np.testing.assert_array_equal(thumbnail_rgb(frames, background, index), expected)


def _children(pid: int) -> list[int]:
    out = []
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            fields = dict(line.split(":\t", 1) for line in status.read_text().splitlines() if ":\t" in line)
        except OSError:
            continue
        if fields.get("PPid", "").strip() == str(pid):
            out.append(int(status.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/status").read_text().find("State:\tZ") < 0
    except OSError:
        return False


@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGKILL])
def test_stopping_the_command_ends_its_drawing_processes(tmp_path: Path, stop: signal.Signals) -> None:
    root = tmp_path / "data"
    build_dataset(root, n=1)
    proc = subprocess.Popen([*CLOTHCLI, "--data", str(root), "review", "--web", "--port", "0", "--jobs", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "COLUMNS": "300"})
    try:
        while "http://" not in proc.stdout.readline():
            assert proc.poll() is None, proc.stderr.read()
        workers = _wait_for(lambda: [p for p in _children(proc.pid) if _alive(p)], 2)
    finally:
        proc.send_signal(stop)
        proc.communicate(timeout=60)
    deadline = time.monotonic() + 20
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [p for p in workers if _alive(p)], "drawing processes outlived the review server"


def _wait_for(found, at_least: int, timeout_s: float = 30.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = found()
        if len(value) >= at_least:
            return value
        time.sleep(0.05)
    raise AssertionError("the drawing processes did not start")
