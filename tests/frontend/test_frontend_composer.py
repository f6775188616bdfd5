"""The composer takes every bound from the `limits` of GET /api/presets (here altered on the way to the page, so
a bound the page kept as its own constant would show), and its Launch box states the seeds as the Seeds field
does."""

from __future__ import annotations

import json

import pytest

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect

LIMITS = {"episodes": [1, 777], "trials": [1, 555], "capability": [0, 3], "agents": [1, 4], "houses": [1, 9],
          "auxiliary": [0, 31], "horizon": [1, 40], "study_configs": [1, 64], "seeds": [1, 3]}


def altered_presets(route):
    resp = route.fetch()
    body = resp.json()
    bounds = body["limits"]["bounds"]  # the per-field table: narrow some of its fields too
    bounds["agent"]["u"]["hi"] = 7.0
    bounds["agent"]["theta"]["hi"] = 50.0
    bounds["agent"]["name"]["max_length"] = 12
    bounds["scenario"]["discount"]["hi"] = 0.99
    body["limits"] = {**LIMITS, "bounds": bounds}
    route.fulfill(response=resp, body=json.dumps(body))


def test_composer_bounds_come_from_the_served_limits(page):
    page.route("**/api/presets", altered_presets)
    page.goto(f"{page.base}/#/compose")
    page.wait_for_selector("#team-table tbody tr")
    fire = page.locator('input[data-field="team.agents[0].fire"]')
    expect(fire).to_have_attribute("max", "3")
    expect(fire).to_have_attribute("min", "0")
    expect(page.locator("#team-table thead")).to_contain_text("Capabilities 0–3")
    for field, hi in (("scenario.houses", "9"), ("scenario.auxiliary", "8"), ("scenario.horizon", "40"),
                      ("scenario.sudden_event", "40"), ("scenario.deadline", "40"), ("episodes", "777"),
                      ("evaluation.trials", "555"), ("seeds", "3")):
        expect(page.locator(f'[data-field="{field}"]')).to_have_attribute("max", hi)
    expect(page.locator("#training-card")).to_contain_text("runs of the same team, 1–3")
    expect(page.locator('input[data-field="team.agents[0].u"]')).to_have_attribute("max", "7")
    expect(page.locator('input[data-field="team.agents[0].theta"]')).to_have_attribute("max", "50")
    expect(page.locator('input[data-field="team.agents[0].name"]')).to_have_attribute("maxlength", "12")
    expect(page.locator('[data-field="scenario.discount"]')).to_have_attribute("max", "0.99")

    # agents: at most 4, so from 3 one more can be added, then adding and duplicating are off
    rows = page.locator("#team-table tbody tr")
    n = rows.count()
    assert n <= 4
    for _ in range(4 - n):
        page.click("#add-agent")
    expect(rows).to_have_count(4)
    expect(page.locator("#add-agent")).to_be_disabled()
    expect(page.get_by_role("button", name="Duplicate agent 1")).to_be_disabled()
    page.click('button[aria-label="Remove agent 4"]')
    expect(page.locator("#add-agent")).to_be_enabled()

    # seeds beyond the served bound are refused at the field before anything is sent
    page.fill('[data-field="seeds"]', "5")
    page.click("#launch-train")
    expect(page.locator('.field-error[data-error-for="seeds"]')).to_have_text("must be an integer in 1..3, got 5")
    assert page.evaluate("location.hash") == "#/compose"


def test_launch_box_states_the_seeds_as_the_seeds_field(page):
    page.goto(f"{page.base}/#/compose")
    page.wait_for_selector("#team-table tbody tr")
    page.fill('[data-field="seeds"]', "1")
    page.fill('[data-field="seed"]', "0")
    plan = page.locator("#launch-plan")
    expect(plan).to_contain_text("Seeds1: seed 0")
    page.fill('[data-field="seed"]', "4")
    page.fill('[data-field="seeds"]', "3")
    expect(plan).to_contain_text("Seeds3: seeds 4–6 (3 jobs)")
    expect(page.locator("#launch-train")).to_have_text("Train 3 seeds")
