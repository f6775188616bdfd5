"""In headless Chromium, under the server's Content-Security-Policy (no 'unsafe-eval', no external origin):
the dashboard renders its plotly charts, works on a server with an API token (from ?token= or asked for), its
CSV links download with it, and /docs (Swagger UI, served locally) renders. Any CSP violation, console error
or request leaving the server fails the test. The full dashboard suite is tests/frontend."""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import pytest
from rel_helpers import ThreadServer
from server_helpers import drain, train_body

from server.api.app import create_app

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "frontend"))
from dash_helpers import Watch  # noqa: E402

pytestmark = pytest.mark.browser
TOKEN = "browser-token-0123456789abcdef"
CSP_WATCH = """window.__csp = [];
document.addEventListener('securitypolicyviolation',
  e => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI + ' ' + (e.sourceFile || '')));"""


@pytest.fixture
def served(client, storage, settings):
    job = client.post("/api/jobs", json=train_body(24, label="csp", evaluation={"trials": 20})).json()
    assert drain(settings) == ["succeeded"]
    app = create_app(storage=storage, settings=dataclasses.replace(settings, token=TOKEN))
    with ThreadServer(app) as s:
        s.run_id = job["run_id"]
        yield s


def _page(browser, base):
    ctx = browser.new_context(viewport={"width": 1280, "height": 800}, accept_downloads=True)
    ctx.add_init_script(CSP_WATCH)
    page = ctx.new_page()
    watch = Watch(base)
    page.on("console", watch.on_console)
    page.on("pageerror", lambda e: watch.errors.append(f"page error: {e}"))
    page.on("request", watch.on_request)
    return ctx, page, watch


def _until(page, js: str, timeout: float = 30):
    """Poll a JS expression (page.wait_for_function would eval it in the page, which the CSP refuses)."""
    deadline = time.monotonic() + timeout
    while not page.evaluate(js):
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {js}")
        page.wait_for_timeout(100)


def _clean(page, watch) -> None:
    csp = page.evaluate("window.__csp")
    problems = watch.problems()
    assert not csp and not problems, (csp, problems)


def test_dashboard_renders_under_the_csp_with_a_token_from_the_url(browser, served):
    ctx, page, watch = _page(browser, served.url)
    try:
        page.goto(f"{served.url}/?token={TOKEN}#/run/{served.run_id}")
        _until(page, "(document.querySelector('#run-curve') || {dataset: {}}).dataset.points === '24'")
        _until(page, "document.querySelectorAll('#run-curve .main-svg').length > 0")  # plotly drew it
        assert "token" not in page.url  # taken out of the address bar (and history)
        assert page.evaluate("localStorage.getItem('htlab.token')") == TOKEN
        with page.expect_download() as dl:
            page.click("a.csv[href*='curve.csv']")
        assert Path(dl.value.path()).read_text().startswith("episode,")  # the cookie authorises plain links
        for view in ("#/compose", "#/jobs", "#/runs", f"#/compare?runs={served.run_id}", "#/studies", "#/model"):
            page.goto(f"{served.url}/{view}")
            _until(page, "document.querySelector('main').children.length > 0")
            page.wait_for_timeout(400)
        _until(page, "document.querySelectorAll('#main .js-plotly-plot').length > 0")  # the model heatmaps
        _clean(page, watch)
    finally:
        ctx.close()


def test_dashboard_asks_for_the_token_when_it_has_none(browser, served):
    ctx, page, watch = _page(browser, served.url)
    watch.allow(r"401")  # the first, unauthorised requests
    asked = []

    def answer(d):
        asked.append(d.message)
        d.accept(TOKEN)

    page.on("dialog", answer)
    try:
        page.goto(f"{served.url}/#/runs")
        _until(page, f"document.body.innerText.includes('#{served.run_id}')")
        assert asked and "API token" in asked[0]
        assert page.evaluate("localStorage.getItem('htlab.token')") == TOKEN
        _clean(page, watch)
    finally:
        ctx.close()


def test_docs_render_offline_under_the_csp(browser, served):
    ctx, page, watch = _page(browser, served.url)
    try:
        page.goto(f"{served.url}/docs")
        _until(page, "document.querySelectorAll('.opblock').length >= 15")
        assert page.evaluate("document.querySelector('.info .title').innerText").startswith("htlab")
        _clean(page, watch)
        # the detector detects: an injected inline script is refused and reported
        page.evaluate("() => { const s = document.createElement('script'); s.textContent = 'window.__ran = 1';"
                      " document.head.append(s); }")
        _until(page, "window.__csp.some(v => v.startsWith('script-src'))", 5)
        assert page.evaluate("window.__ran") is None
    finally:
        ctx.close()
