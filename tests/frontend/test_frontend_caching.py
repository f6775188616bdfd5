"""The dashboard sends the validators (issue 23, item 2; frontend/js/api.js): a finished run opened again asks
with If-None-Match, gets 304 with no body, and shows the run as the first time."""

from __future__ import annotations

import time
import urllib.parse

import pytest

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect


def test_a_finished_run_opened_again_is_a_304_and_looks_the_same(page, trained):
    rid = trained[0]
    paths = {f"/api/runs/{rid}", f"/api/runs/{rid}/curve", f"/api/runs/{rid}/evaluation"}
    seen = []  # (path, If-None-Match sent, status)

    def on_response(resp):
        path = urllib.parse.urlsplit(resp.url).path
        if path in paths:
            seen.append((path, resp.request.headers.get("if-none-match"), resp.status))

    def wait_all(what: str) -> list[tuple]:
        deadline = time.monotonic() + 30
        while {p for p, _, _ in seen} != paths:
            assert time.monotonic() < deadline, f"{what}: {seen}"
            page.wait_for_timeout(50)
        return list(seen)

    page.on("response", on_response)
    page.goto(f"{page.base}/#/run/{rid}")
    first = wait_all("the run's first load")
    assert all(tag is None and status == 200 for _, tag, status in first), first
    expect(page.locator("#run-stats")).not_to_be_empty(timeout=30_000)
    shown = page.inner_text("main")
    seen.clear()
    page.goto(f"{page.base}/#/runs")
    expect(page.locator("#runs-table")).to_be_visible(timeout=30_000)
    page.goto(f"{page.base}/#/run/{rid}")
    again = wait_all("the run opened again")
    assert all(tag and tag.startswith('W/"') and status == 304 for _, tag, status in again), again
    expect(page.locator("#run-stats")).not_to_be_empty(timeout=30_000)
    page.wait_for_timeout(500)
    assert page.inner_text("main") == shown
