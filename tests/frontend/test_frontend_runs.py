"""The runs list at scale and the run page's tags in headless Chromium: server-side filters and pages (in the URL,
so a reload or a copied link reopens them), a selection kept across filters into Compare, and tag edits with the
422 marked at the field. Screenshots: runs-filtered.png, runs-page2.png, run-tags.png."""

from __future__ import annotations

import re
import urllib.parse

import pytest
from dash_helpers import shot

from core.experiments.configs import build_config
from storage import Storage
from storage import runs as run_sql

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect
BULK = 60


@pytest.fixture(scope="module")
def bulk(server):
    """60 finished runs written straight into the server's database (no job, nothing to train), tagged `bulk`;
    deleted again after the module so the other views see only their own runs."""
    st = Storage(server.db)
    ids = []
    with st.db.write() as c:
        for i in range(BULK):
            cfg = build_config(("fig4-nh0", "firefighting-classic")[i % 2], None, seed=i, horizon=10 + i % 3).to_dict()
            rid = run_sql.insert(c, job_id=None, label=f"bulk {i}", preset=cfg["preset"], tags=["bulk"], config=cfg,
                                 seed=i, code_version="test", episodes_total=cfg["episodes"], now=1.0e9 + i,
                                 status="succeeded")
            run_sql.update(c, rid, 1.0e9 + i, episodes_done=cfg["episodes"],
                           summary={"score_last20": i / 10} if i % 3 else
                           {"mean_score": i / 7, "score_ci95": [i / 7 - 0.1, i / 7 + 0.1], "failure_rate": 0.5,
                            "eval_trials": 10, "score_last20": 0.1})
            ids.append(rid)
    st.close()
    yield ids
    for rid in ids:
        server.request("DELETE", f"/api/runs/{rid}")


def runs_url(page, **params) -> str:
    return f"{page.base}/#/runs?" + urllib.parse.urlencode(params)


def row_ids(page) -> list[int]:
    return [int(x) for x in page.eval_on_selector_all("#runs-table tbody tr", "trs => trs.map(t => t.dataset.run)")]


def api_ids(server, **params) -> tuple[list[int], int]:
    res = server.get("/api/runs?" + urllib.parse.urlencode(params))
    return [r["id"] for r in res["items"]], res["total"]


def test_filters_pages_and_selection_into_compare(page, server, trained, bulk):
    asked = []
    page.on("request", lambda req: asked.append(urllib.parse.urlsplit(req.url).path))
    page.goto(runs_url(page, tag="bulk"))
    rows = page.locator("#runs-table tbody tr")
    expect(rows).to_have_count(50)
    # one request for the page of runs (and one for the filters' choices), none per run
    assert "/api/runs" in asked and "/api/runs/facets" in asked
    assert not [u for u in asked if re.fullmatch(r"/api/runs/\d+.*", u)], asked
    expect(page.locator("#runs-count")).to_have_text(f"1–50 of {BULK}")
    expect(page.locator("#runs-tag")).to_have_value("bulk")
    assert row_ids(page) == api_ids(server, tag="bulk", limit=50)[0]
    page.click("#runs-next")
    expect(rows).to_have_count(BULK - 50)
    expect(page.locator("#runs-page")).to_have_text("Page 2 of 2")
    assert "page=2" in page.url
    assert row_ids(page) == api_ids(server, tag="bulk", limit=50, offset=50)[0]
    shot(page, "runs-page2")

    # the team filter (a select of the teams present, each with its count), shareable by its link
    team = server.get("/api/runs?preset=firefighting-classic&limit=1")["items"][0]["team"]
    page.select_option("#runs-team", team["key"])
    want, total = api_ids(server, tag="bulk", team=team["key"], limit=50)
    expect(page.locator("#runs-count")).to_have_text(f"1–{total} of {total}")
    assert row_ids(page) == want and total == BULK // 2
    assert "page=" not in page.url and f"team={team['key']}" in page.url
    expect(page.locator("#runs-table tbody tr").first).to_contain_text("2 agents · F 1·1 · R 0·0")
    # sorting is the server's: by score, the evaluated runs first
    page.click('button[data-sort="score"]')
    want = api_ids(server, tag="bulk", team=team["key"], sort="-score", limit=50)[0]
    page.wait_for_function(f"[...document.querySelectorAll('#runs-table tbody tr')].map(t => +t.dataset.run)"
                           f".join() === {','.join(map(str, want))!r}")
    page.reload()  # the link reopens the same list
    expect(page.locator("#runs-team")).to_have_value(team["key"])
    expect(page.locator("#runs-tag")).to_have_value("bulk")
    expect(page.locator('th:has(button[data-sort="score"])')).to_have_attribute("aria-sort", "descending")
    expect(rows).to_have_count(total)
    page.select_option("#runs-scenario", "firefighting-classic:3h:T11")
    expect(rows).to_have_count(api_ids(server, tag="bulk", team=team["key"], scenario="firefighting-classic:3h:T11")[1])
    page.fill("#runs-search", "bulk 1")  # label words, on the server
    want, total = api_ids(server, tag="bulk", team=team["key"], scenario="firefighting-classic:3h:T11", q="bulk 1")
    expect(rows).to_have_count(total)
    assert sorted(row_ids(page)) == sorted(want) and total > 0
    shot(page, "runs-filtered")
    assert not [u for u in asked if re.fullmatch(r"/api/runs/\d+.*", u)]

    # a selection outlives a change of filters; Compare opens the selected runs
    page.click("#runs-reset")
    page.select_option("#runs-status", "succeeded")
    page.select_option("#runs-preset", "fig4-nh1")
    expect(page.locator(f'#runs-table input[data-run="{trained[0]}"]')).to_be_visible()
    expect(page.locator(f'#runs-table input[data-run="{bulk[0]}"]')).to_have_count(0)
    page.check(f'#runs-table input[data-run="{trained[0]}"]')
    page.select_option("#runs-preset", "fig4-nh2")
    page.check(f'#runs-table input[data-run="{trained[2]}"]')
    expect(page.locator("#compare-selected")).to_have_text("Compare 2 runs")
    page.click("#compare-selected")
    page.wait_for_url(re.compile(r"#/compare\?runs="))
    assert sorted(int(x) for x in re.search(r"runs=([\d,]+)", page.url).group(1).split(",")) == \
        sorted([trained[0], trained[2]])
    expect(page.locator("#compare-chips .chip")).to_have_count(2)


def test_run_page_edits_tags_and_marks_a_bad_one(page, server, trained):
    rid = trained[1]
    page.watch.allow(r"422")  # the deliberately bad tag's response
    page.goto(f"{page.base}/#/run/{rid}")
    page.wait_for_selector("#run-tags")
    try:
        page.fill("#run-tags", "paper bad/tag")
        page.click("#save-tags")
        alert = page.locator("#tags-msg [role=alert]")
        expect(alert).to_contain_text("tags[1]")
        expect(page.locator("#run-tags")).to_have_class(re.compile("invalid"))
        expect(page.locator("#run-tags")).to_be_focused()
        assert server.get(f"/api/runs/{rid}")["tags"] == []  # nothing saved
        page.fill("#run-tags", "paper, fig4 paper")
        page.fill("#run-label", "tagged run")
        page.click("#save-tags")
        expect(page.locator("#tags-msg")).to_have_text("Saved.")
        expect(page.locator("#run-tag-chips a.chip")).to_have_text(["#paper", "#fig4"])
        run = server.get(f"/api/runs/{rid}")
        assert run["tags"] == ["paper", "fig4"] and run["label"] == "tagged run"
        expect(page.locator("h1")).to_contain_text("tagged run")
        shot(page, "run-tags", at="#tags-card")
        page.click("#run-tag-chips a.chip >> text=#paper")  # a tag opens the runs it marks
        page.wait_for_url(re.compile(r"#/runs\?tag=paper"))
        expect(page.locator("#runs-table tbody tr")).to_have_count(1)
        assert row_ids(page) == [rid]
    finally:
        server.request("PATCH", f"/api/runs/{rid}", {"tags": [], "label": "fig4-nh1"})
