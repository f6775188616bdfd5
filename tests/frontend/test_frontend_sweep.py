"""Sweeps as a new user makes them: from the composer, vary θ of agent 0 over 4 values x 2 seeds (tiny episodes),
read the run count in the Launch box, launch one sweep job, and the Sweep view shows its charts with the server's
numbers; a bad value is refused at its row; a two-field sweep draws heatmaps; the Jobs view links to it."""

from __future__ import annotations

import re

import pytest
from dash_helpers import shot

from core.learning.config import DEFAULT_LEARNER, LEARNER_COSTS

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect


def compose_tiny(page):
    page.goto(f"{page.base}/#/compose")
    page.wait_for_selector("#team-table tbody tr")
    page.select_option("#preset-select", "fig4-nh1")
    page.click("#load-preset")
    page.fill('[data-field="scenario.horizon"]', "10")
    page.fill('[data-field="episodes"]', "16")
    page.fill('[data-field="seeds"]', "2")
    page.fill('[data-field="evaluation.trials"]', "20")


def test_a_theta_sweep_from_the_composer_runs_as_one_job_and_shows_its_chart(page, server):
    compose_tiny(page)
    page.click("#vary-add")
    # the first field offered is θ of agent 1 (index 0) over 0.5, 1, 2, 5
    expect(page.locator("#vary-field-0")).to_have_value("theta")
    expect(page.locator("#vary-agents-0")).to_have_value("0")
    page.fill("#vary-values-0", "0.5, 1, 2, 5")
    expect(page.locator("#vary-rows .hint")).to_have_text("4 values: 0.5, 1, 2, 5")
    expect(page.locator("#sweep-runs")).to_have_text("4 points × 2 seeds = 8 runs, one job")
    expect(page.locator("#sweep-eta")).to_have_text(re.compile(r"^about \d+ (s|min)$"))
    cost = f"{DEFAULT_LEARNER} costs {LEARNER_COSTS[DEFAULT_LEARNER]:g}x"  # the estimate scales by the learner's cost
    expect(page.locator("#sweep-eta")).to_have_attribute("title", re.compile(re.escape(cost)))
    expect(page.locator("#launch-train")).to_have_text("Launch sweep (8 runs)")
    # the team table marks the input the sweep replaces: agent 1's theta, not agent 2's
    expect(page.locator('[data-field="team.agents[0].theta"]')).to_have_class(re.compile(r"\bvaried\b"))
    expect(page.locator('[data-field="team.agents[1].theta"]')).not_to_have_class(re.compile(r"\bvaried\b"))
    # a range says the same: 0.5:5:4 is 0.5, 2, 3.5, 5
    page.fill("#vary-values-0", "0.5:5:4")
    expect(page.locator("#vary-rows .hint")).to_have_text("4 values: 0.5, 2, 3.5, 5")
    page.fill("#vary-values-0", "0.5, 1, 2, 5")
    shot(page, "sweep-composer", at="#launch-card")

    page.click("#launch-train")
    page.wait_for_function("/^#\\/sweep\\/\\d+$/.test(location.hash)")
    job_id = int(page.evaluate("location.hash").split("/")[-1])
    job = server.get(f"/api/jobs/{job_id}")
    assert job["kind"] == "sweep" and len(job["run_ids"]) == 8
    assert job["request"]["vary"] == [{"field": "theta", "agents": [0], "values": [0.5, 1, 2, 5]}]
    assert job["request"]["seeds"] == 2 and job["request"]["episodes"] == 16
    assert server.wait_job(job_id, timeout=240)["status"] == "succeeded"

    page.wait_for_selector("#sweep-score .main-svg", timeout=60000)
    page.wait_for_selector("#sweep-curves .main-svg", timeout=30000)
    res = server.get(f"/api/sweeps/{job_id}")["results"]
    # the chart draws the server's numbers: team means with their CIs, the baselines and the potential beside
    data = page.evaluate("""() => document.querySelector('#sweep-score').data.map(t => ({name: t.name, x: t.x, y: t.y,
        plus: t.error_y ? t.error_y.array : null}))""")
    team = data[0]
    assert team["x"] == ["0.5", "1", "2", "5"]
    assert team["y"] == [p["score"]["mean"] for p in res["points"]]
    assert team["plus"] == pytest.approx([p["score"]["ci95"][1] - p["score"]["mean"] for p in res["points"]])
    names = [t["name"] for t in data]
    assert any(n.startswith("optimum") for n in names) and "random" in names
    opt = next(t for t in data if t["name"].startswith("optimum"))
    assert opt["y"] == [p["baselines"]["optimum"]["mean"] for p in res["points"]]
    planner = next(t for t in data if t["name"] == "planner (own belief)")  # beside the optimum, dashed
    assert planner["y"] == [p["baselines"]["planner"]["mean"] for p in res["points"]]
    rows = page.locator("#sweep-table tbody tr")
    expect(rows).to_have_count(4)
    expect(rows.first.locator("th")).to_have_text("theta[0]=0.5")
    ids = {r["label"]: r["run_id"] for r in res["runs"]}
    first = ",".join(str(ids[lab]) for lab in res["points"][0]["runs"])
    expect(rows.first.get_by_role("link", name="compare 2 seeds of theta[0]=0.5")).to_have_attribute(
        "href", f"#/compare?runs={first}")
    # a CSV beside every chart, from the server
    for chart in ("score", "failure", "completion", "curves"):
        link = page.locator(f"#sweep-{chart}-card a.csv")
        expect(link).to_have_attribute("href", f"/api/sweeps/{job_id}/{chart}.csv")
    with page.expect_download() as dl:
        page.locator("#sweep-score-card a.csv").click()
    assert dl.value.suggested_filename == f"htlab-sweep-job{job_id}-score.csv"
    shot(page, "sweep-view")
    shot(page, "sweep-view-curves", at="#sweep-curves-card")

    # reachable from the Jobs view
    page.goto(f"{page.base}/#/jobs?job={job_id}")
    link = page.locator(f'#jobs-table tr[data-job="{job_id}"] a', has_text="Results")
    expect(link).to_have_attribute("href", f"#/sweep/{job_id}")
    link.click()
    page.wait_for_selector("#sweep-score .main-svg", timeout=30000)


def test_a_settings_field_switched_to_vary_makes_a_grid(page):
    compose_tiny(page)
    page.click("#vary-add")  # theta of agent 1 over 0.5, 1, 2, 5
    page.click('[data-vary="scenario.horizon"]')  # the Scenario card's Horizon, switched to vary
    expect(page.locator("#vary-field-1")).to_have_value("horizon")
    expect(page.locator("#vary-values-1")).to_be_focused()
    expect(page.locator("#vary-agents-1")).to_be_hidden()  # a scenario field has no agents
    page.fill("#vary-values-1", "10, 20, 30")
    expect(page.locator("#sweep-runs")).to_have_text("12 points × 2 seeds = 24 runs, one job")
    expect(page.locator('[data-field="scenario.horizon"]')).to_have_class(re.compile(r"\bvaried\b"))
    page.click('[data-vary="episodes"]')  # a third field: refused, two make a grid
    expect(page.locator("#toasts")).to_contain_text("at most 2 fields")
    expect(page.locator(".vary-row")).to_have_count(2)
    shot(page, "sweep-composer-grid", at="#sweep-card")
    page.click('button[aria-label="Stop varying field 1"]')
    expect(page.locator("#vary-field-0")).to_have_value("horizon")
    expect(page.locator("#sweep-runs")).to_have_text("3 points × 2 seeds = 6 runs, one job")


def test_a_bad_value_is_refused_at_its_row(page):
    page.watch.allow("422")
    compose_tiny(page)
    page.click("#vary-add")
    page.fill("#vary-values-0", "0.5, -1")
    page.click("#launch-train")
    err = page.locator('.field-error[data-error-for="vary[0].values"]')
    expect(err).to_contain_text("theta must be a number in [0.0, 1000000.0], got -1.0")
    expect(page.locator("#vary-values-0")).to_be_focused()
    expect(page.locator("#vary-values-0")).to_have_attribute("aria-invalid", "true")
    assert page.evaluate("location.hash") == "#/compose"
    page.fill("#vary-values-0", "0.5, 1")  # typing clears it
    expect(err).to_have_count(0)


def test_a_grid_sweep_draws_heatmaps(page, tiny_sweep):
    page.goto(f"{page.base}/#/sweep/{tiny_sweep}")
    page.wait_for_selector("#sweep-score .main-svg", timeout=30000)
    z = page.evaluate("document.querySelector('#sweep-score').data[0].z")
    res = page.context.request.get(f"{page.base}/api/sweeps/{tiny_sweep}").json()["results"]
    assert z == res["grid"]["z"]["score"] and len(z) == 2 and len(z[0]) == 2
    # the share of the planner beside the share of the potential, the server's grid drawn as it is
    page.wait_for_selector("#sweep-planner-fraction .main-svg")
    pf = page.evaluate("document.querySelector('#sweep-planner-fraction').data[0].z")
    assert pf == res["grid"]["z"]["planner_fraction"] and any(v is not None for row in pf for v in row)
    expect(page.locator("#sweep-planner-fraction-card, #sweep-planner-fraction").first).to_be_visible()
    expect(page.locator("#sweep-table tbody tr")).to_have_count(4)
    shot(page, "sweep-grid")
    page.goto(f"{page.base}/#/sweep")
    expect(page.locator(f'#sweep-jobs a[href="#/sweep/{tiny_sweep}"]')).to_be_visible()
