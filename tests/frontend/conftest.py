"""Fixtures for the dashboard tests: a real `htlab serve` on a free loopback port with a temp database,
headless Debian Chromium driven by Playwright, and a page that fails the test on any console error or any
request leaving the server. Without /usr/bin/chromium these tests skip when run by hand and fail under
`make test` (HTLAB_FULL_SUITE=1, tests/conftest.py)."""

from __future__ import annotations

import functools
import time

import pytest
from dash_helpers import VIEWPORT, Server, Watch, tiny_train


def pytest_configure(config):
    config.addinivalue_line("markers", "dark: open the page with a dark colour-scheme preference")


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("htlab-dashboard"))
    yield s
    s.stop()


@pytest.fixture(scope="session")
def trained(server):
    """Three evaluated runs made through the API: two seeds of fig4-nh1 and one of fig4-nh2."""
    jobs = [server.post("/api/jobs", tiny_train("fig4-nh1", 0)), server.post("/api/jobs", tiny_train("fig4-nh1", 1)),
            server.post("/api/jobs", tiny_train("fig4-nh2", 0))]
    done = [server.wait_job(j["id"]) for j in jobs]
    assert all(j["status"] == "succeeded" for j in done), done
    return [j["run_id"] for j in done]


@pytest.fixture(scope="session")
def fig4a_study(server):
    """A finished tiny Fig. 4a study job (its id): the views that need a study open it by id. Under the variant
    fig5-h30 as well, which changes nothing Fig. 4a uses (no extra runs): the page shows its robustness table."""
    job = server.post("/api/jobs", {"kind": "study", "study": "fig4a", "quick": True, "episodes": 20, "seeds": 1,
                                    "trials": 30, "variants": ["fig5-h30"]})
    done = server.wait_job(job["id"], timeout=240)
    assert done["status"] == "succeeded", done
    return done["id"]


@pytest.fixture(scope="session")
def tiny_sweep(server):
    """A finished tiny sweep job (its id): a 2 x 2 grid (agent 0's theta x every agent's b_th) x 2 seeds."""
    job = server.post("/api/jobs", {"kind": "sweep", "preset": "fig4-nh1", "episodes": 16, "trials": 20, "seeds": 2,
                                    "config": {"scenario": {"horizon": 10}}, "name": "grid",
                                    "vary": [{"field": "theta", "agents": [0], "values": [0.5, 5]},
                                             {"field": "b_th", "values": [0.5, 0.9]}]})
    done = server.wait_job(job["id"], timeout=240)
    assert done["status"] == "succeeded", done
    return done["id"]


SEARCH_BODY = {"kind": "search", "team_size": 3, "ranges": {"fire": [0, 5], "rescue": [0, 5]},
               "fixed": {"sensing": 2, "comm": 2}, "budget": {"mean": {"fire": 2, "rescue": 2}}, "horizon": 3,
               "top": 2, "random": 1, "seeds": 2, "episodes": 16, "trials": 20}


@pytest.fixture(scope="session")
def tiny_search(server):
    """A finished tiny design search job (its id): the paper's 3-agent space with mean fire and rescue 2 (109
    compositions ranked by potential at horizon 3), the top 2 and 1 random trained in 2 rungs."""
    job = server.post("/api/jobs", SEARCH_BODY)
    done = server.wait_job(job["id"], timeout=240)
    assert done["status"] == "succeeded", done
    return done["id"]


def poll_js(page, expression, *, arg=None, timeout=None, polling=None):
    """page.wait_for_function, polled with page.evaluate: wait_for_function evals its predicate inside the page,
    which the server's Content-Security-Policy (no 'unsafe-eval') refuses; evaluate goes through the debugger."""
    deadline = time.monotonic() + (30_000 if timeout is None else timeout) / 1000
    while True:
        value = page.evaluate(expression) if arg is None else page.evaluate(expression, arg)
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {expression}")
        page.wait_for_timeout(50)


@pytest.fixture
def page(browser, server, request):
    dark = request.node.get_closest_marker("dark") is not None
    ctx = browser.new_context(viewport=VIEWPORT, accept_downloads=True, color_scheme="dark" if dark else "light")
    pg = ctx.new_page()
    watch = Watch(server.base)
    pg.on("console", watch.on_console)
    pg.on("pageerror", lambda e: watch.errors.append(f"page error: {e}"))
    pg.on("request", watch.on_request)
    pg.watch = watch
    pg.base = server.base
    pg.wait_for_function = functools.partial(poll_js, pg)  # the server's CSP refuses Playwright's in-page eval
    yield pg
    problems = watch.problems()
    ctx.close()
    assert not problems, "\n".join(problems)
