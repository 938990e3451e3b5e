"""`review --web` on a 1000-iteration simulated store: time to the first page, thumbnails per second.

    .venv/bin/python bench/bench_review_web.py [--data DIR] [--jobs N] [--no-browser]

Builds the store once if DIR has none (`sim dataset --garments 25 --iterations 40 --tactile-size 320x240
--seed 0`, a few minutes; default DIR /tmp/clothcli-bench-review-web), empties the thumbnail cache, serves
it in-process (the page of 48), then prints:

1. first page over HTTP: the page's HTML and its grid JSON (what the browser needs before drawing tiles);
2. first page with all 48 thumbnails, cold (nothing cached; six connections at once, as a browser opens)
   and cached;
3. thumbnails/s cold and cached on 144 thumbnails the page did not prefetch;
4. with Debian's chromium (unless --no-browser): navigation start to every thumbnail of the grid loaded,
   on a cold page and on a cached one — what a reviewer waits for.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from web_client import ReviewClient  # noqa: E402

from clothcli.cli.app import run  # noqa: E402
from clothcli.store.catalog import CATALOG_FILENAME, Catalog  # noqa: E402
from clothcli.web.app import DEFAULT_PER_PAGE, ReviewSite  # noqa: E402
from clothcli.web.render import CACHE_DIR  # noqa: E402
from clothcli.web.server import ReviewServer  # noqa: E402

N_ITERATIONS = 1000
BROWSER_CONNECTIONS = 6


def ensure_store(root: Path) -> list[int]:
    if not (root / CATALOG_FILENAME).exists():
        print(f"building the 1000-iteration store in {root} (once) ...", flush=True)
        code = run(["--data", str(root), "sim", "dataset", "--garments", "25", "--iterations", "40",
                    "--tactile-size", "320x240", "--seed", "0", "--jobs", str(os.cpu_count() or 1)])
        if code != 0:
            raise SystemExit(f"sim dataset failed ({code})")
    with Catalog.open(root, create=False) as catalog:
        ids = [r.id for r in catalog.iterations()]
    if len(ids) < N_ITERATIONS:
        raise SystemExit(f"{root} holds {len(ids)} iterations, fewer than {N_ITERATIONS}; pick another --data")
    return ids[:N_ITERATIONS]


def fetch_all(client: ReviewClient, ids: list[int]) -> float:
    """Seconds to fetch these thumbnails over BROWSER_CONNECTIONS connections."""
    start = time.perf_counter()
    with ThreadPoolExecutor(BROWSER_CONNECTIONS) as pool:
        replies = list(pool.map(lambda i: client.get(f"/thumb/{i}"), ids))
    elapsed = time.perf_counter() - start
    bad = [r.status for r in replies if r.status != 200]
    if bad:
        raise SystemExit(f"thumbnail requests failed: {bad[:5]}")
    return elapsed


def first_page(client: ReviewClient, page: int) -> tuple[float, float]:
    """(seconds to the page's HTML + grid JSON, seconds until its thumbnails are all loaded too)."""
    start = time.perf_counter()
    assert client.get("/").status == 200
    data = client.get(f"/api/page?page={page}").json()
    markup_s = time.perf_counter() - start
    fetch_all(client, [it["id"] for it in data["items"]])
    return markup_s, time.perf_counter() - start


def browser_first_page(url: str, page_index: int) -> float | None:
    """Navigation start to every grid thumbnail loaded, in headless chromium; None without chromium."""
    if not (Path("/usr/bin/chromium").exists() and Path("/usr/bin/chromedriver").exists()):
        return None
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    profile = Path("/tmp") / f"clothcli-bench-chromium-{os.getpid()}"
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 f"--user-data-dir={profile}", "--window-size=1600,1000", "--disable-dev-shm-usage"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(executable_path="/usr/bin/chromedriver"), options=options)
    try:
        driver.get("about:blank")
        start = time.perf_counter()
        driver.get(f"{url}&page={page_index + 1}")
        deadline = start + 120
        while time.perf_counter() < deadline:
            done = driver.execute_script(
                f"const imgs = [...document.querySelectorAll('#grid img')];"
                f"return state.page === {page_index} && imgs.length > 0 && "
                f"imgs.every(i => i.complete && i.naturalWidth > 0)")
            if done:
                return time.perf_counter() - start
            time.sleep(0.01)
        raise SystemExit("the browser did not show the page within 120 s")
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", type=Path, default=Path("/tmp/clothcli-bench-review-web"))
    parser.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)))
    parser.add_argument("--no-browser", action="store_true")
    args = parser.parse_args()
    ids = ensure_store(args.data)
    shutil.rmtree(args.data / CACHE_DIR, ignore_errors=True)
    server = ReviewServer(ReviewSite(args.data, ids, "bench", "bench", jobs=args.jobs)).start_thread()
    try:
        time.sleep(3.0)  # the drawing processes finish importing, as they do while a user opens the URL
        client = ReviewClient(server.base_url, server.token)
        cold_markup, cold_page = first_page(client, 0)
        cached_markup, cached_page = first_page(client, 0)
        sample = ids[10 * DEFAULT_PER_PAGE:13 * DEFAULT_PER_PAGE]  # pages no request has prefetched
        cold_s = fetch_all(client, sample)
        cached_s = fetch_all(client, sample)
        browser = None if args.no_browser else (browser_first_page(server.url, 15), browser_first_page(server.url, 15))
    finally:
        server.stop()
    per_page = DEFAULT_PER_PAGE
    print(f"store: {len(ids)} iterations at 320x240 in {args.data}; {args.jobs} drawing processes; "
          f"{per_page} per page; {os.cpu_count()} cores")
    print(f"first page, HTML + grid JSON:    {1000 * cold_markup:7.1f} ms (again: {1000 * cached_markup:.1f} ms)")
    print(f"first page with its {per_page} thumbnails:    cold {cold_page:6.2f} s   cached {cached_page:6.2f} s")
    print(f"thumbnails/s ({len(sample)}, {BROWSER_CONNECTIONS} connections): cold {len(sample) / cold_s:7.1f}"
          f"   cached {len(sample) / cached_s:7.1f}")
    if browser is not None and browser[0] is not None:
        print(f"chromium, navigation to every thumbnail shown: cold {browser[0]:6.2f} s   cached {browser[1]:6.2f} s")


if __name__ == "__main__":
    main()
