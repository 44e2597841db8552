"""The small run of tests/optimize_report (80 trials of a tiny study), the small sweep of tests/sweep
(3 heights, 30 trials each) and one headless Chromium.

The browser is Debian's ``chromium`` (``.ci/run`` installs it), driven by Playwright for Python
(no ``playwright install``); every page is opened offline, every request but the page's own is
aborted and recorded, and its console errors and page errors are collected.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.optimize_report.conftest import Run, run, tiny_problem, tiny_study  # noqa: F401 - the same small run
from tests.sweep.conftest import study_file, sweep  # noqa: F401 - the same small sweep

CHROMIUM = os.environ.get("EXODESIGN_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VIEWPORT = {"width": 1400, "height": 1000}


@pytest.fixture(scope="session")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    if not Path(CHROMIUM).is_file():
        pytest.skip(f"no Chromium at {CHROMIUM} (Debian: apt-get install chromium)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


class Page:
    """A loaded report.html: the Playwright page, and what it logged and asked of the network."""

    def __init__(self, page, errors, requests):
        self.page, self.errors, self.requests = page, errors, requests

    def js(self, expr, arg=None):
        return self.page.evaluate(expr, arg)


def open_page(browser, path: Path) -> Page:
    ctx = browser.new_context(offline=True, viewport=VIEWPORT)
    page = ctx.new_page()
    errors: list[str] = []
    requests: list[str] = []
    page.on("console", lambda m: errors.append(f"console.{m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))

    uri = path.resolve().as_uri()

    def route(r):                  # the page itself only: no network, and no other file next to it
        if r.request.url == uri:
            r.continue_()
        else:
            requests.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    page.goto(uri)
    page.wait_for_function("document.body.dataset.ready === '1'", timeout=30_000)
    return Page(page, errors, requests)


@pytest.fixture(scope="module")
def report(browser, run):
    """One loaded page for the module's tests (each leaves it in a state the others accept)."""
    p = open_page(browser, run.folder / "report.html")
    yield p
    p.page.context.close()
