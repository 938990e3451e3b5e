"""The review page in a real browser: Debian's headless Chromium driven through chromedriver (selenium).

The test opens the page with its token, marks iterations with the keyboard (i, n + a note, shift+V, u,
PageDown, v), reloads, and checks the catalog; a second tab and a terminal review see and keep each
other's verdicts; a page without the token, and another site's page posting to the server, write nothing.
A screenshot of the grid is saved as an artefact (`build/test-artifacts/review_web_grid.png`, or under
$CLOTHCLI_TEST_ARTIFACTS); docs/figures/review_web_grid.png is that picture.

Needs `apt-get install chromium chromium-driver` (.ci/run does it). Outside CI the test is skipped, with
that reason, where they are missing; in CI (CI=true) it fails instead.
"""

from __future__ import annotations

import http.server
import os
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from web_client import CLOTHCLI

from clothcli.cli.app import run
from clothcli.store.catalog import Catalog
from clothcli.web.app import ReviewSite
from clothcli.web.server import ReviewServer

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
PER_PAGE = 20
ARTIFACTS = Path(os.environ.get("CLOTHCLI_TEST_ARTIFACTS", Path(__file__).resolve().parents[1] / "build" /
                                "test-artifacts"))


def _browser_missing() -> str | None:
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not Path(p).exists()]
    if missing:
        return (f"{' and '.join(missing)} not found: the browser test needs Debian's chromium and chromium-driver "
                f"(apt-get install chromium chromium-driver; .ci/run installs them)")
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[dev]')"
    return None


@pytest.fixture(scope="module")
def browser() -> Iterator:
    reason = _browser_missing()
    if reason is not None:
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(reason + " — and CI must run this test")
        pytest.skip(reason)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    profile = Path(os.environ.get("TMPDIR", "/tmp")) / f"clothcli-chromium-{os.getpid()}"
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 f"--user-data-dir={profile}", "--window-size=1600,1000", "--hide-scrollbars",
                 "--disable-dev-shm-usage"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(60)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[int]]:
    """A small simulated store (real GelSight renderings): 3 garments x 10 iterations at 320x240."""
    root = tmp_path_factory.mktemp("browser") / "data"
    assert run(["--data", str(root), "sim", "dataset", "--garments", "3", "--iterations", "10", "--tactile-size",
                "320x240", "--seed", "3", "--jobs", "2"]) == 0
    with Catalog.open(root, create=False) as catalog:
        return root, [r.id for r in catalog.iterations()]


@pytest.fixture(scope="module")
def server(store: tuple[Path, list[int]]) -> Iterator[ReviewServer]:
    root, ids = store
    served = ReviewServer(ReviewSite(root, ids, "ana", f"{len(ids)} iterations of all garments", per_page=PER_PAGE,
                                     jobs=2)).start_thread()
    yield served
    served.stop()


def _wait(what: str, ok: Callable[[], object], timeout_s: float = 30.0) -> object:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = ok()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _tiles(driver) -> list:
    from selenium.webdriver.common.by import By

    return driver.find_elements(By.CSS_SELECTOR, "#grid .tile")


def _states(driver) -> list[str]:
    return driver.execute_script(
        "return [...document.querySelectorAll('#grid .tile')].map(t => t.dataset.state + "
        "(t.classList.contains('pending') ? '*' : ''))")


def _open(driver, url: str, n_tiles: int = PER_PAGE) -> None:
    driver.get(url)
    _wait("the grid", lambda: len(_tiles(driver)) == n_tiles)
    _wait("every thumbnail", lambda: driver.execute_script(
        "return [...document.querySelectorAll('#grid img')].every(i => i.complete && i.naturalWidth > 0)"), 60)


def _keys(driver, *keys: str) -> None:
    from selenium.webdriver.common.action_chains import ActionChains

    for key in keys:
        ActionChains(driver).send_keys(key).perform()


def _catalog(root: Path, ids: list[int]) -> list[tuple[str, str | None, str | None]]:
    with Catalog.open(root, create=False) as catalog:
        out = []
        for i in ids:
            row = catalog.iteration(i)
            history = catalog.review_history(i)
            out.append((row.review_state, history[-1]["author"] if history else None,
                        history[-1]["note"] if history else None))
        return out


def test_mark_with_the_keyboard_reload_and_check_the_catalog(browser, server, store) -> None:
    from selenium.webdriver.common.keys import Keys

    root, ids = store
    page1 = ids[:PER_PAGE]
    _open(browser, server.url)
    assert _states(browser) == ["unreviewed"] * PER_PAGE
    _keys(browser, "i")  # the first tile invalid; the focus moves on
    _wait("the first verdict", lambda: _states(browser)[0] == "invalid")
    _keys(browser, Keys.ARROW_RIGHT, "n")
    _wait("the note field", lambda: browser.switch_to.active_element.get_attribute("id") == "note-input")
    _keys(browser, "gel smudged", Keys.ENTER, "i")
    _wait("the second verdict", lambda: _states(browser)[2] == "invalid")
    _keys(browser, "V")  # shift+V: the rest of the page valid
    _wait("the page verdict", lambda: _states(browser) == ["invalid", "valid", "invalid"] + ["valid"] * (PER_PAGE - 3))
    assert _catalog(root, page1[:3]) == [("invalid", "ana", ""), ("valid", "ana", ""),
                                         ("invalid", "ana", "gel smudged")]
    assert {s for s, _a, _n in _catalog(root, page1[3:])} == {"valid"}
    _keys(browser, "u")  # undo the page verdict: back to unreviewed, the two invalid ones stay
    undone = ["invalid", "unreviewed", "invalid"] + ["unreviewed"] * (PER_PAGE - 3)
    _wait("the undo", lambda: _states(browser) == undone)
    assert [s for s, _a, _n in _catalog(root, page1)] == _states(browser)
    _keys(browser, "V")
    _wait("the page verdict again", lambda: _states(browser).count("valid") == PER_PAGE - 2)
    _keys(browser, Keys.PAGE_DOWN)
    _wait("page 2", lambda: browser.find_element("id", "pageinfo").text == "page 2 / 2")
    _wait("page 2's tiles", lambda: [t.get_attribute("data-id") for t in _tiles(browser)] ==
          [str(i) for i in ids[PER_PAGE:]])
    _keys(browser, Keys.ARROW_DOWN, "v")  # one row down (the grid's columns), then valid
    columns = browser.execute_script("return columns()")
    _wait("a page 2 verdict", lambda: _states(browser)[columns] == "valid")
    browser.refresh()  # the page shows what the catalog holds, nothing kept only in the browser
    _open(browser, server.url)
    assert _states(browser) == ["invalid", "valid", "invalid"] + ["valid"] * (PER_PAGE - 3)
    assert [s for s, _a, _n in _catalog(root, page1)] == _states(browser)
    assert _catalog(root, [ids[PER_PAGE + columns]]) == [("valid", "ana", "")]
    with Catalog.open(root, create=False) as catalog:
        assert all(r["source"] == "person" for i in page1 for r in catalog.review_history(i))


def test_a_second_tab_and_a_terminal_review_see_each_others_verdicts(browser, server, store) -> None:
    from selenium.webdriver.common.keys import Keys

    root, ids = store
    _open(browser, server.url)
    first_tab = browser.current_window_handle
    before = _states(browser)[0]
    browser.switch_to.new_window("tab")
    _open(browser, server.url)
    second_tab = browser.current_window_handle
    other = "valid" if before == "invalid" else "invalid"
    _keys(browser, other[0])  # the second tab changes the first iteration's verdict
    _wait("the second tab's verdict", lambda: _states(browser)[0] == other)
    browser.switch_to.window(first_tab)
    _wait("the second tab's verdict in the first tab", lambda: _states(browser)[0] == other, 10)
    _keys(browser, Keys.HOME, before[0])  # and the first tab changes it back
    _wait("the first tab's verdict", lambda: _states(browser)[0] == before)
    assert run(["--data", str(root), "review", "--set", "invalid", str(ids[5]), "--author", "term"]) == 0
    _wait("the terminal's verdict in the first tab", lambda: _states(browser)[5] == "invalid", 10)
    browser.switch_to.window(second_tab)
    _wait("the first tab's verdict in the second tab", lambda: _states(browser)[0] == before, 10)
    _wait("the terminal's verdict in the second tab", lambda: _states(browser)[5] == "invalid", 10)
    with Catalog.open(root, create=False) as catalog:
        history = [(r["verdict"], r["author"]) for r in catalog.review_history(ids[0])]
        assert [(r["verdict"], r["author"]) for r in catalog.review_history(ids[5])][-1] == ("invalid", "term")
    assert history[-2:] == [(other, "ana"), (before, "ana")]  # both tabs' verdicts kept, the latest counts
    browser.close()
    browser.switch_to.window(first_tab)

    # the screenshot of the grid, with verdicts of every kind on it, and the detail panel filled
    _open(browser, server.url)
    _keys(browser, Keys.ARROW_RIGHT, Keys.ARROW_RIGHT)
    _wait("the focused tile's details", lambda: browser.execute_script(
        "const td = document.querySelector('#attributes td:nth-child(2)');"
        "return td !== null && td.textContent === String(focused().id)"))
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    browser.save_screenshot(str(ARTIFACTS / "review_web_grid.png"))
    assert (ARTIFACTS / "review_web_grid.png").stat().st_size > 50_000


def _n_reviews(root: Path) -> int:
    with Catalog.open(root, create=False) as catalog:
        return catalog.conn.execute("SELECT COUNT(*) FROM reviews").fetchone()[0]


def test_a_page_without_the_token_writes_nothing(browser, server, store, tmp_path: Path) -> None:
    root, ids = store
    before = _n_reviews(root)
    base = server.base_url
    browser.get(base + "/")  # no token
    assert "403" in browser.find_element("tag name", "body").text
    _keys(browser, "v", "V", "i")
    status = browser.execute_script(
        "return fetch('/api/verdict', {method: 'POST', headers: {'Content-Type': 'application/json'},"
        f" body: JSON.stringify({{ids: [{ids[0]}], verdict: 'invalid'}})}}).then(r => r.status)")
    assert status == 403
    # another site's page (another port: another origin) posting to the review server, as a CSRF would
    attacker = tmp_path / "site"
    attacker.mkdir()
    (attacker / "index.html").write_text(
        "<!doctype html><form id=f method=POST enctype=text/plain "
        f"action='{base}/api/verdict?token=guess'>"
        f"<input name='{{\"ids\": [{ids[0]}], \"verdict\": \"invalid\", \"x\": \"'"
        " value='\"}'></form><script>"
        f"fetch('{base}/api/verdict', {{method: 'POST', mode: 'cors', headers: {{'Content-Type': 'application/json',"
        f" 'X-Clothcli-Token': 'guess'}}, body: '{{\"ids\": [{ids[0]}], \"verdict\": \"invalid\"}}'}})"
        ".catch(() => {}).finally(() => document.getElementById('f').submit());</script>")
    handler = lambda *a, **k: http.server.SimpleHTTPRequestHandler(*a, directory=str(attacker), **k)  # noqa: E731
    site = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=site.serve_forever, daemon=True).start()
    try:
        browser.get(f"http://127.0.0.1:{site.server_address[1]}/index.html")
        _wait("the form post to land on the review server", lambda: "403" in browser.page_source, 20)
    finally:
        site.shutdown()
    assert _n_reviews(root) == before


def test_the_command_line_page_opens_in_the_browser(browser, tmp_path: Path) -> None:
    """`clothcli review --web` as a user starts it: the printed URL opens the grid."""
    root = tmp_path / "data"
    assert run(["--data", str(root), "sim", "dataset", "--garments", "1", "--iterations", "2", "--tactile-size",
                "160x120", "--seed", "1", "--jobs", "1"]) == 0
    proc = subprocess.Popen([*CLOTHCLI, "--data", str(root), "review", "--web", "--port", "0", "--jobs", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "COLUMNS": "300"})
    try:
        url = ""
        while not url:
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            url = next((w for w in line.split() if w.startswith("http://")), "")
        _open(browser, url, n_tiles=2)
        assert "2 unreviewed iterations of all garments" in browser.find_element("id", "selection").text
    finally:
        proc.terminate()
        proc.wait(60)
