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


def sel_ids(page) -> list[int]:
    m = re.search(r"[?&]sel=([\d,]+)", page.url)
    return sorted(int(x) for x in m.group(1).split(",")) if m else []


def test_select_all_says_page_or_every_match_and_does_both(page, server, bulk):
    page.goto(runs_url(page, tag="bulk"))
    rows = page.locator("#runs-table tbody tr")
    expect(rows).to_have_count(50)
    text = page.locator("#runs-selection-text")
    expect(text).to_have_text("No runs selected.")
    expect(page.locator("#select-all")).to_have_attribute("aria-label", "Select all runs on this page")
    expect(page.locator("#select-page")).to_have_text("Select this page (50)")
    expect(page.locator("#select-matches")).to_have_text(f"Select every match ({BULK}, all pages)")
    page.check("#select-all")  # the header box ticks this page only, and says so
    expect(text).to_have_text(f"All 50 runs on this page are selected; {BULK} match.")
    assert sel_ids(page) == sorted(row_ids(page))
    expect(page.locator("#select-page")).to_be_disabled()
    page.click("#select-matches")  # every run the filters match, on every page, from the server
    expect(text).to_have_text(f"All {BULK} runs that match are selected.")
    assert sel_ids(page) == sorted(bulk) == sorted(server.get("/api/runs/ids?tag=bulk")["ids"])
    expect(page.locator("#select-matches")).to_be_disabled()
    expect(page.locator("#compare-selected")).to_be_disabled()  # Compare takes at most 20
    expect(page.locator("#compare-selected")).to_have_attribute("title", "Compare takes at most 20 runs")
    shot(page, "runs-select-every-match")
    page.click("#runs-next")  # the second page's runs are ticked too
    expect(rows).to_have_count(BULK - 50)
    expect(page.locator("#runs-table tbody input:checked")).to_have_count(BULK - 50)
    page.uncheck("#select-all")
    expect(text).to_have_text("50 runs selected (0 on this page).")
    page.click("#clear-selection")
    expect(text).to_have_text("No runs selected.")
    page.click("#select-page")  # the bar's page button: the same as the header box
    expect(text).to_have_text(f"All {BULK - 50} runs on this page are selected; {BULK} match.")
    assert sel_ids(page) == sorted(row_ids(page))
    # a narrower filter: every match is that filter's matches
    page.click("#clear-selection")
    page.fill("#runs-search", "bulk 1")
    want, total = api_ids(server, tag="bulk", q="bulk 1", limit=100)
    expect(page.locator("#runs-count")).to_have_text(f"1–{total} of {total}")
    page.click("#select-matches")
    expect(text).to_have_text(f"All {total} runs that match are selected.")
    assert sel_ids(page) == sorted(want)


def test_a_failed_load_of_the_runs_is_an_error_notice(page, server, bulk):
    page.watch.allow(r"Failed to load resource")
    page.goto(runs_url(page, tag="bulk"))
    expect(page.locator("#runs-table tbody tr")).to_have_count(50)
    failing = {"on": True}
    page.route(re.compile(r"/api/runs\?"), lambda route: route.abort() if failing["on"] else route.continue_())
    page.click("#runs-next")
    notice = page.locator("#runs-error .notice.err")
    expect(notice).to_contain_text("Could not load the runs")
    expect(page.locator("#runs-table tbody tr")).to_have_count(50)  # the last good page stays
    shot(page, "runs-load-error")
    failing["on"] = False
    expect(page.locator("#runs-table tbody tr")).to_have_count(BULK - 50, timeout=20000)  # the next poll
    expect(page.locator("#runs-error")).to_be_empty()


MANY = 320


@pytest.fixture(scope="module")
def many(server):
    """320 runs written straight into the database, the oldest labelled "needle"; deleted after the module."""
    st = Storage(server.db)
    ids = []
    cfg = build_config("fig4-nh0", None, seed=0, horizon=10).to_dict()
    with st.db.write() as c:
        for i in range(MANY):
            rid = run_sql.insert(c, job_id=None, label="needle in the haystack" if i == 0 else f"hay {i}",
                                 preset=cfg["preset"], tags=["hay"], config=cfg, seed=i, code_version="test",
                                 episodes_total=cfg["episodes"], now=1.0e9 + i, status="succeeded")
            ids.append(rid)
    yield ids
    for rid in ids:
        st.delete_run(rid)
    st.close()


def test_compare_add_a_run_searches_every_run_on_the_server(page, server, trained, many):
    """The needle is older than the newest 300 runs (what the old menu listed): the search box finds it by a word
    of its label and by its id, the keyboard adds it, and a failed search is an error notice."""
    needle = many[0]
    newest = [r["id"] for r in server.get("/api/runs?limit=300")["items"]]
    assert needle not in newest
    page.goto(f"{page.base}/#/compare?runs={trained[0]}")
    expect(page.locator("#compare-chips .chip")).to_have_count(1)
    box = page.locator("#add-run")
    box.click()
    expect(page.locator("#add-run-status")).to_contain_text("on the server, newest first; type more to narrow")
    expect(box).to_have_attribute("aria-expanded", "true")
    box.fill("needle")
    opts = page.locator("#add-run-list [role=option]")
    expect(opts).to_have_count(1)
    expect(opts.first).to_contain_text(f"#{needle} needle in the haystack")
    expect(page.locator("#add-run-status")).to_have_text("1 run matches “needle”.")
    shot(page, "compare-add-run")
    box.press("ArrowDown")
    expect(box).to_have_attribute("aria-activedescendant", f"add-run-opt-{needle}")
    box.press("Enter")
    expect(page.locator("#compare-chips .chip")).to_have_count(2)
    assert f"runs={trained[0]},{needle}" in page.url
    expect(box).to_have_value("")
    box.fill(f"#{needle}")  # by its id; shown as already compared, not added twice
    expect(opts).to_have_count(1)
    expect(opts.first).to_have_attribute("aria-disabled", "true")
    box.press("ArrowDown")
    box.press("Enter")
    expect(page.locator("#compare-chips .chip")).to_have_count(2)
    box.fill("hay")  # many matches: the newest 20, and how many there are
    expect(opts).to_have_count(20)
    expect(page.locator("#add-run-status")).to_have_text(
        f"The newest 20 of {MANY} runs match “hay”; type more to narrow.")
    box.press("Escape")
    expect(box).to_have_attribute("aria-expanded", "false")
    page.watch.allow(r"Failed to load resource")
    page.route(re.compile(r"/api/runs\?"), lambda route: route.abort())
    box.fill("needle again")
    expect(page.locator("#add-run-error .notice.err")).to_contain_text("Could not search the runs")
    page.unroute(re.compile(r"/api/runs\?"))
    box.fill("needle")
    expect(opts).to_have_count(1)
    expect(page.locator("#add-run-error")).to_be_empty()
