"""The composer's Launch box shows what the team could reach before any training, as the team is edited: the
potential (knows the state), the planner (knows the model, decides from its own belief) where the server has it,
and random, on the same few hundred trials, every number the server's (POST /api/potential), a CSV beside them.
Beyond what a request computes, the box says so and offers a button that runs the same body as a `potential`
job and shows its answer when it is done. Screenshots: estimate.png, estimate-beyond.png, estimate-job.png."""

from __future__ import annotations

import re

import pytest
from dash_helpers import shot

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect


def record_estimate_bodies(page):
    page.on("request", lambda req: setattr(page, "last_estimate", req.post_data_json)
            if req.url.endswith("/api/potential") and req.method == "POST" else None)


def contains(stored, sent) -> bool:
    if isinstance(sent, dict):
        # the server stores the request without its nulls (a rational agent's theta)
        return isinstance(stored, dict) and all(contains(stored[k], v) if k in stored else v is None
                                                for k, v in sent.items())
    if isinstance(sent, list):
        return isinstance(stored, list) and len(stored) == len(sent) and all(map(contains, stored, sent))
    return stored == sent


def rows(page) -> dict[str, tuple[str, str]]:
    return {r.get_attribute("data-policy"): (r.locator("td").nth(0).inner_text(), r.locator("td").nth(1).inner_text())
            for r in page.locator("#estimate-table tbody tr").all()}


def test_the_launch_box_estimates_the_team_as_it_is_edited(page, server):
    record_estimate_bodies(page)
    page.goto(f"{page.base}/#/compose")
    page.wait_for_selector("#team-table tbody tr")
    page.select_option("#preset-select", "fig4-nh1")
    page.click("#load-preset")
    expect(page.locator("#estimate-table")).to_be_visible(timeout=30000)
    sent = page.last_estimate
    assert sent["evaluation"] == {"trials": 300} and set(sent["config"]) == {"scenario", "team"}
    want = server.post("/api/potential", sent)
    got = rows(page)
    assert got["potential"][0] == f"{want['simulated']['mean']:.2f}"
    assert got["random"][0] == f"{want['random']['mean']:.2f}"
    if want.get("planner"):
        assert got["planner"][0] == f"{want['planner']['mean']:.2f}"
        expect(page.locator('#estimate-table tr[data-policy="planner"]')).to_contain_text(
            "knows the model, decides from its own belief")
    expect(page.locator('#estimate-table tr[data-policy="potential"]')).to_contain_text("knows the state")
    expect(page.locator("#launch-estimate")).to_contain_text(f"exact potential {want['value']:.3f}")
    with page.expect_download() as dl:
        page.click("#launch-estimate button.csv")
    text = dl.value.path().read_text()
    assert text.startswith("policy,trials,mean,") and f"{want['simulated']['mean']}" in text
    shot(page, "estimate", at="#launch-card")

    # an edit of the team asks again; an edit of the training settings does not
    page.fill('[data-field="team.agents[0].fire"]', "4")
    expect(page.locator("#estimate-table")).to_be_visible(timeout=30000)
    page.wait_for_function("document.querySelector('#launch-estimate').getAttribute('aria-busy') === 'false'")
    assert page.last_estimate["config"]["team"]["agents"][0]["fire"] == 4
    again = server.post("/api/potential", page.last_estimate)
    expect(page.locator('#estimate-table tr[data-policy="potential"] td').first).to_have_text(
        f"{again['simulated']['mean']:.2f}")
    # the box marks itself busy in the input's own handler when the body changed: right after the edit, it is not
    page.fill('[data-field="episodes"]', "123")
    assert page.evaluate("""(() => { const b = document.querySelector('#launch-estimate');
      return b.getAttribute('aria-busy') === 'false' && !!b.querySelector('#estimate-table'); })()""")


def test_beyond_the_request_bound_a_button_runs_it_as_a_job(page, server):
    """5 houses is beyond the exact solver (its heuristic is simulated trial by trial): the box says it is not
    estimated as you edit, and its button runs the same body as a `potential` job, whose answer it shows."""
    page.watch.allow(r"status of 422 .*/api/potential")  # the bound's answer, expected
    record_estimate_bodies(page)
    page.goto(f"{page.base}/#/compose")
    page.wait_for_selector("#team-table tbody tr")
    page.select_option("#preset-select", "fig4-nh1")
    page.click("#load-preset")
    expect(page.locator("#estimate-table")).to_be_visible(timeout=30000)
    page.fill('[data-field="scenario.horizon"]', "4")
    page.fill('[data-field="scenario.houses"]', "5")
    bound = page.locator("#estimate-bound")
    expect(bound).to_contain_text("Not estimated as you edit: 3 agents on 5 houses is beyond the exact solver",
                                  timeout=30000)
    expect(page.locator("#estimate-job")).to_have_text("Estimate as a job (300 trials)")
    shot(page, "estimate-beyond", at="#launch-card")
    sent = page.last_estimate
    page.click("#estimate-job")
    expect(page.locator("#estimate-table")).to_be_visible(timeout=120000)
    jobs = server.get("/api/jobs?kind=potential")["items"]
    job = jobs[0]
    assert job["status"] == "succeeded" and job["request"]["kind"] == "potential"
    assert contains(job["request"], sent)  # the very body the box asked the request for (the server adds defaults)
    res = job["result"]
    assert res["method"] == "heuristic" and res["trials"] == 300
    expect(page.locator('#estimate-table tr[data-policy="potential"]')).to_contain_text("heuristic (not a bound)")
    expect(page.locator('#estimate-table tr[data-policy="potential"] td').first).to_have_text(
        f"{res['simulated']['mean']:.2f}")
    expect(page.locator("#launch-estimate")).to_contain_text(re.compile(rf"300 trials · job #{job['id']}"))
    shot(page, "estimate-job", at="#launch-card")
