"""The one job-results page (frontend/js/jobpage.js) in each of its three views, Studies, Sweeps and Search: the head
says what the job does, the job card shows its status and links to the Jobs view, the results are drawn once the
job has succeeded, a request that fails while it polls is an error notice in the job card (cleared when the server
answers again), and a job of another kind or one that does not exist is a notice, not an empty page. A running
job's card shows its progress bar and a Cancel button that cancels it. Screenshots: jobpage-<view>.png,
jobpage-error.png, jobpage-running.png."""

from __future__ import annotations

import re

import pytest
from dash_helpers import shot

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect

# view -> (the hash of a job's page, the ids' prefix, a selector that is there once the results are drawn)
VIEWS = {
    "study": ("#/studies?job={job}", "study-job", "#claims-table tbody tr"),
    "sweep": ("#/sweep/{job}", "sweep", "#sweep-table tbody tr"),
    "search": ("#/search/{job}", "search", "#search-table tbody tr"),
}


@pytest.fixture
def job_of(fig4a_study, tiny_sweep, tiny_search):
    return {"study": fig4a_study, "sweep": tiny_sweep, "search": tiny_search}


@pytest.mark.parametrize("view", list(VIEWS))
def test_the_shared_page_shows_the_job_and_its_results_and_a_failed_poll(page, server, job_of, view):
    hash_, prefix, drawn = VIEWS[view]
    job = job_of[view]
    want = server.get(f"/api/jobs/{job}")
    page.watch.allow(r"Failed to load resource")  # the aborted request below
    failing = {"on": True}
    page.route(re.compile(rf"/api/jobs/{job}$"), lambda route: route.abort() if failing["on"] else route.continue_())
    page.goto(f"{page.base}/{hash_.format(job=job)}")
    notice = page.locator(f"#{prefix}-error")
    expect(notice).to_contain_text(f"Could not load job #{job}")
    expect(notice.locator(".notice.err")).to_be_visible()
    expect(page.locator(drawn).first).not_to_be_visible()
    shot(page, "jobpage-error")
    failing["on"] = False  # the server answers again: the next poll clears the notice and draws the results
    expect(page.locator(drawn).first).to_be_visible(timeout=20000)
    expect(notice).to_be_empty()
    card = page.locator(f"#{prefix}-jobcard")
    expect(card.locator(".pill")).to_have_text("succeeded")
    expect(card.locator(f'a[href="#/jobs?job={job}"]')).to_be_visible()
    expect(card.locator("[data-action=cancel]")).to_have_count(0)  # nothing to cancel
    expect(card).to_contain_text("100% done")
    about = page.locator(f"#{prefix}-about")
    if view == "study":
        expect(about).to_contain_text("Fig. 4a")
        expect(about).to_contain_text("also under fig5-h30")
    elif view == "sweep":
        expect(about).to_contain_text(f"{len(want['run_ids'])} runs (2 seeds per point)")
    else:
        expect(about).to_contain_text("Compositions of 3 agents; top 2 and 1 random trained.")
    shot(page, f"jobpage-{view}")


@pytest.mark.parametrize("view", list(VIEWS))
def test_a_missing_job_or_one_of_another_kind_is_a_notice(page, server, trained, view):
    hash_, prefix, _ = VIEWS[view]
    page.watch.allow(r"status of 404")
    page.goto(f"{page.base}/{hash_.format(job=999999)}")
    expect(page.locator(f"#{prefix}-error")).to_contain_text("Job #999999 not found")
    train_job = server.get(f"/api/runs/{trained[0]}")["job_id"]
    page.goto(f"{page.base}/{hash_.format(job=train_job)}")
    expect(page.locator(f"#{prefix}-error")).to_contain_text(f"Job #{train_job} is a train job, not a {view}.")


def test_a_running_jobs_card_shows_progress_and_cancels_it(page, server):
    """A sweep long enough to be caught running: its card has the progress bar, the phase and a Cancel button;
    Cancel asks the server, and the card ends cancelled with its no-results line."""
    job = server.post("/api/jobs", {"kind": "sweep", "preset": "fig4-nh1", "episodes": 5000, "trials": 20, "seeds": 1,
                                    "vary": [{"field": "theta", "agents": [0], "values": [0.5, 5]}]})
    page.goto(f"{page.base}/#/sweep/{job['id']}")
    card = page.locator("#sweep-jobcard")
    expect(card.locator("[role=progressbar]")).to_be_visible()
    expect(card.locator("[data-action=cancel]")).to_be_visible()
    expect(card.locator(".pill")).to_have_text(re.compile("queued|running"))
    shot(page, "jobpage-running")
    card.locator("[data-action=cancel]").click()
    expect(card.locator(".pill")).to_have_text("cancelled", timeout=60000)
    expect(card).to_contain_text("This sweep has no results (its job cancelled).")
    expect(card.locator("[role=progressbar]")).to_have_count(0)
    assert server.get(f"/api/jobs/{job['id']}")["status"] == "cancelled"
