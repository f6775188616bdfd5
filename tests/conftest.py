"""Fixtures shared across the test tree.

One headless Chromium per session: Playwright's sync API allows one running
instance per process, so the dashboard and the reliability browser tests share it.
`one_torch_thread`: what the core pipeline and the server tests train under.

Under `make test` (which sets HTLAB_FULL_SUITE=1) a skipped test or module is a failure: what the suite
needs (Chromium at /usr/bin/chromium, Playwright, axe-core, Ray) is put there by the Makefile's install
steps, so a skip there hides a broken install. Run by hand without HTLAB_FULL_SUITE, a test whose piece is
missing (a developer without Chromium: the browser tests) is skipped, saying what installs it.

`make test` runs the suite in two pytest-xdist processes (`--dist loadgroup`). Each module is one group, so
its module fixtures (a server, a study) are made once per run (the session's Chromium and dashboard server
once per process); every Ray test is one group, since one local Ray instance at a time is what a 2-core
machine holds. The Ray and browser groups are dealt first: the longest work starts at once and the short
modules fill in around it. In a worker process torch gets one intra-op thread: two processes on two
cores, each spinning two threads, only contend."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

# No timed assertions: hypothesis' default 200 ms deadline per example failed sizing tests on a loaded machine
# (DeadlineExceeded, 376 ms). Every property test runs without one; pytest-timeout still bounds a hang.
settings.register_profile("htlab", deadline=None)
settings.load_profile("htlab")

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
FULL_SUITE = os.environ.get("HTLAB_FULL_SUITE") == "1"


def _skip_fails(rep) -> None:
    if FULL_SUITE and rep.skipped and not hasattr(rep, "wasxfail"):
        reason = rep.longrepr[2] if isinstance(rep.longrepr, tuple) else str(rep.longrepr)
        rep.outcome = "failed"
        rep.longrepr = f"skipped under make test (HTLAB_FULL_SUITE=1), where nothing may be: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    _skip_fails(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield  # a module-level importorskip
    _skip_fails(outcome.get_result())


def _heavy(item) -> int:
    """0 for the Ray tests, 1 for the browser tests, 2 for the rest: the order xdist deals the groups in."""
    return 0 if item.get_closest_marker("ray") else 1 if item.get_closest_marker("browser") else 2


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            ray = item.get_closest_marker("ray") is not None
            item.add_marker(pytest.mark.xdist_group("ray" if ray else item.nodeid.split("::")[0]))
    if os.environ.get("PYTEST_XDIST_WORKER"):  # the long groups first, so the short ones fill in around them
        items.sort(key=_heavy)


def pytest_configure(config):
    if os.environ.get("PYTEST_XDIST_WORKER"):
        import torch

        torch.set_num_threads(1)


@pytest.fixture(scope="session")
def browser():
    """Headless Chromium; without /usr/bin/chromium a skip by hand (`make browser-deps` installs it), a
    failure under `make test`."""
    if not os.path.exists(CHROMIUM):
        pytest.skip(f"{CHROMIUM} is missing (make browser-deps, or apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api")
    pw = sync_api.sync_playwright().start()
    b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
    yield b
    b.close()
    pw.stop()


@pytest.fixture
def one_torch_thread():
    """Like the workers: tiny networks, one intra-op thread (more only contend for the cores)."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
