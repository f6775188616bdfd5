"""The Search view as a new user meets it: compose a 3-agent search with mean fire and rescue capability 2, see
how many compositions are admissible before launch (the server counts), launch it, and find every admissible
composition ranked by potential with the top ones trained; the scatter and the Pareto chart drawn, a CSV beside
each, "Open in composer" on a row; a bad range marked at its input. Tiny episodes and trials, horizon 3."""

from __future__ import annotations

import re

import pytest
from dash_helpers import shot

from core.experiments.search_space import SearchSpace

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect

EXAMPLE = {"team_size": 3, "ranges": {"fire": [0, 5], "rescue": [0, 5]}, "fixed": {"sensing": 2, "comm": 2},
           "budget": {"mean": {"fire": 2, "rescue": 2}}}


def fill(page, selector: str, value) -> None:
    page.locator(selector).fill(str(value))


def test_compose_preview_launch_and_results(page, server):
    admissible = SearchSpace.from_dict(EXAMPLE).count()
    page.goto(f"{page.base}/#/search")
    expect(page.locator("#search-admissible")).to_have_text(str(admissible))  # the defaults are the paper's space
    expect(page.locator("#search-preview")).to_contain_text("exact potential")
    for name, v in (("horizon", 3), ("top", 2), ("random", 1), ("seeds", 2), ("episodes", 16), ("trials", 20)):
        fill(page, f'#search-form [data-field="{name}"]', v)
    expect(page.locator("#search-preview")).to_contain_text("Stage two trains 3")
    expect(page.locator("#search-preview")).to_contain_text("rung 2: up to 1 × 2 seeds × 16 episodes")
    shot(page, "search-compose")
    page.locator("#search-launch").click()
    page.wait_for_url(re.compile(r"#/search/\d+$"))
    jid = int(page.url.rsplit("/", 1)[1])
    server.wait_job(jid, timeout=240)
    rows = page.locator("#search-table tbody tr")
    expect(rows).to_have_count(admissible, timeout=60000)
    res = server.get(f"/api/searches/{jid}")["results"]
    pots = [r["potential"] for r in res["ranked"]]
    assert pots == sorted(pots, reverse=True) and len(pots) == admissible
    shown = [float(x) for x in page.locator("#search-table tbody tr td:nth-child(3)").all_inner_texts()]
    assert shown == [round(p, 4) for p in pots]
    trained = page.locator('#search-table tbody tr[data-trained="1"]')
    expect(trained).to_have_count(3)
    expect(trained.nth(0)).to_have_attribute("data-rank", "1")
    expect(trained.nth(1)).to_have_attribute("data-rank", "2")
    page.wait_for_selector("#search-scatter .main-svg")
    page.wait_for_selector("#search-pareto .main-svg")
    rho = res["scatter"]["spearman"]
    expect(page.locator("#search-scatter-card")).to_contain_text("Spearman")
    if rho is not None:
        expect(page.locator("#search-scatter-card")).to_contain_text(f"{rho:.2f}")
    for card, table in (("#search-scatter-card", "scatter"), ("#search-pareto-card", "pareto"),
                        ("#search-table-card", "ranked")):
        href = page.locator(f"{card} a.csv").get_attribute("href")
        assert href == f"/api/searches/{jid}/{table}.csv"
        resp = page.context.request.get(page.base + href)
        assert resp.ok and resp.text().startswith("rank,label")
    shot(page, "search-results")
    shot(page, "search-table", at="#search-table-card")
    page.goto(f"{page.base}/#/jobs?job={jid}")  # the Jobs view links the search's results
    expect(page.locator(f'#jobs-table a[href="#/search/{jid}"]')).to_be_visible()
    page.goto(f"{page.base}/#/search/{jid}")
    expect(rows).to_have_count(admissible, timeout=30000)
    first = res["ranked"][0]
    page.locator('#search-table tbody tr[data-rank="1"] button').click()
    page.wait_for_url(re.compile(r"#/compose$"))
    page.wait_for_selector("#team-table tbody tr")
    saved = page.evaluate("JSON.parse(localStorage.getItem('htlab.composer.v1'))")
    assert [[a[k] for k in ("fire", "rescue", "sensing", "comm")] for a in saved["agents"]] == \
        [[a[k] for k in ("fire", "rescue", "sensing", "comm")] for a in first["agents"]]
    assert saved["scenario"]["horizon"] == 3


def test_a_bad_range_is_marked_at_its_input(page):
    page.watch.allow(r"status of 422 .*/api/searches/preview")  # the preview's answer to a bad body, expected
    page.goto(f"{page.base}/#/search")
    expect(page.locator("#search-admissible")).to_be_visible()
    fill(page, '#search-form [data-field="ranges.fire[1]"]', 7)
    bad = page.locator('#search-form [data-field="ranges.fire[1]"]')
    expect(bad).to_have_attribute("aria-invalid", "true")
    expect(page.locator("#search-form .field-error, #search-form [role=alert]").first).to_contain_text("0..5")
    expect(page.locator("#search-launch")).to_be_disabled()
    fill(page, '#search-form [data-field="ranges.fire[1]"]', 5)
    page.locator('#search-form [data-field="budget.mean.fire"]').fill("6")
    expect(page.locator("#search-preview-error")).to_contain_text("budget")
    shot(page, "search-bad-budget")
    page.locator('#search-form [data-field="budget.mean.fire"]').fill("2")
    expect(page.locator("#search-admissible")).to_have_text("109")
    expect(page.locator("#search-launch")).to_be_enabled()


def test_a_cost_budget_counts_what_the_server_counts(page, server):
    page.goto(f"{page.base}/#/search")
    expect(page.locator("#search-admissible")).to_be_visible()
    page.get_by_label("a cost per level and a total").check()
    page.locator('#search-form [data-field="objective"]').select_option("score_cost")
    body = {"team_size": 3, "ranges": {"fire": [0, 5], "rescue": [0, 5]}, "fixed": {"sensing": 2, "comm": 2},
            "budget": {"cost": {"fire": [0, 1, 2, 3, 4, 5], "rescue": [0, 1, 2, 3, 4, 5]}, "total": 6},
            "objective": "score_cost"}
    for total, shown in ((6, None), (9, "more than 500")):  # 9: more than enumerate_max, so sampled
        page.locator('#search-form [data-field="budget.total"]').fill(str(total))
        want = server.post("/api/searches/preview", {**body, "budget": {**body["budget"], "total": total}})
        assert want["admissible"] == (None if shown else SearchSpace.from_dict(body).count())
        expect(page.locator("#search-admissible")).to_have_text(shown or f"{want['admissible']:,}")
    expect(page.locator("#search-preview")).to_contain_text("samples 200 of them with Optuna")
    level5 = page.locator('#search-attrs tr[data-attr="fire"] input[aria-label="Fire: cost of level 5"]')
    expect(level5).to_have_value("5")
    shot(page, "search-cost-budget")
