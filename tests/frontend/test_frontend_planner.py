"""The planner where an evaluation is shown (issue 22): each agent alone, from its own belief, on the exact
potential's Q-values. The run page's "Of planner" column is the server's planner_fraction of every row, the
optimum and planner rows say what each knows, the mean-score card and the summary CSV carry it, the trials CSV has
the planner's trials; Compare, a study and a sweep show "Of planner" beside "Of potential"; Search shows every
composition's planner score and rank and Spearman's rho of the learned score against each ranking. A summary
without the planner (from before it) shows no such column. Screenshot: planner-run.png."""

from __future__ import annotations

import csv
import io
import json
import re

import pytest
from dash_helpers import shot

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect

POTENTIAL_KNOWS = "knows the state"
PLANNER_KNOWS = "knows the model, decides from its own belief"
EVALUATION = re.compile(r"/api/runs/\d+/evaluation(\?|$)")


def pct(f, digits: int = 0) -> str:
    return "—" if f is None else f"{100 * f:.{digits}f}%"  # as the page's toFixed


def js_num(x, digits: int) -> str:
    """format.js num(): an integer as it is, else toFixed(digits)."""
    return str(int(x)) if float(x).is_integer() else f"{x:.{digits}f}"


def test_run_page_shows_every_share_of_the_planner_and_what_each_reference_knows(page, server, trained):
    for rid in trained:
        ev = server.get(f"/api/runs/{rid}/evaluation")["summary"]
        assert "planner" in ev["baselines"] and ev["planner"]["knows"] == PLANNER_KNOWS
        page.goto(f"{page.base}/#/run/{rid}")
        page.wait_for_selector("#eval-hist .main-svg")
        expect(page.locator("#eval-summary thead")).to_contain_text("Of planner")
        rows = page.locator("#eval-summary tbody tr")
        expect(rows.nth(1)).to_have_attribute("data-policy", "optimum")
        expect(rows.nth(2)).to_have_attribute("data-policy", "planner")  # right after the optimum
        for policy, s in [("team", ev["team"]), *ev["baselines"].items()]:
            row = page.locator(f'#eval-summary tr[data-policy="{policy}"]')
            expect(row.locator('td[data-col="of-planner"]')).to_have_text(pct(s["planner_fraction"]))
            expect(row.locator('td[data-col="potential"]')).to_have_text(pct(s["potential_fraction"]))
        expect(page.locator('#eval-summary tr[data-policy="planner"] th')).to_contain_text(PLANNER_KNOWS)
        expect(page.locator('#eval-summary tr[data-policy="optimum"] th')).to_contain_text(POTENTIAL_KNOWS)
        expect(page.locator('#eval-summary tr[data-policy="team"] th .knows')).to_have_count(0)
        run = server.get(f"/api/runs/{rid}")
        expect(page.locator("#run-stats")).to_contain_text(f"{pct(run['summary']['planner_fraction'])} of planner")
    shot(page, "planner-run", at="#eval-card")

    # the summary CSV (built from the server's summary) has the planner row and planner_fraction of every row
    with page.expect_download() as dl:
        page.locator("#eval-card button.csv", has_text="Summary CSV").click()
    table = {r["policy"]: r for r in csv.DictReader(io.StringIO(dl.value.path().read_text()))}
    assert "planner" in table
    for policy, s in [("team", ev["team"]), *ev["baselines"].items()]:
        assert float(table[policy]["planner_fraction"]) == pytest.approx(s["planner_fraction"], rel=1e-12)
    assert table["planner"]["knows"] == PLANNER_KNOWS
    # the trials CSV (the server's) has the planner's trials
    href = page.locator("#eval-card a.csv", has_text="Trials CSV").get_attribute("href")
    trials = list(csv.DictReader(io.StringIO(page.context.request.get(page.base + href).text())))
    assert sum(r["policy"] == "planner" for r in trials) == ev["baselines"]["planner"]["trials"]


def without_planner(summary: dict):
    """A summary from after the potential but before the planner."""
    summary.pop("planner", None)
    summary["baselines"].pop("planner", None)
    for s in [summary["team"], *summary["baselines"].values()]:
        s.pop("planner_fraction", None)


def test_a_summary_without_the_planner_shows_no_planner_column(page, server, trained):
    rid = trained[0]

    def handle(route):
        resp = route.fetch()
        body = resp.json()
        without_planner(body["summary"])
        body["baseline_trials"].pop("planner", None)
        route.fulfill(response=resp, body=json.dumps(body))
    page.route(EVALUATION, handle)
    page.goto(f"{page.base}/#/run/{rid}")
    page.wait_for_selector("#eval-hist .main-svg")
    expect(page.locator("#eval-summary thead")).to_contain_text("Of potential")
    expect(page.locator("#eval-summary thead")).not_to_contain_text("Of planner")
    expect(page.locator('#eval-summary td[data-col="of-planner"]')).to_have_count(0)
    expect(page.locator('#eval-summary tr[data-policy="planner"]')).to_have_count(0)


def test_compare_shows_the_share_of_the_planner_per_seed(page, server, trained):
    ids = ",".join(map(str, trained))
    page.goto(f"{page.base}/#/compare?runs={ids}")
    page.wait_for_selector("#compare-summary tbody tr")
    res = server.get(f"/api/compare?runs={ids}")
    evs = res["evaluations"]
    expect(page.locator("#compare-summary thead")).to_contain_text("Of planner")
    rows = page.locator("#compare-summary tbody tr")
    expect(rows).to_have_count(len(res["groups"]))
    for j, g in enumerate(res["groups"]):
        shares = " · ".join(pct(evs[str(r)]["team"]["planner_fraction"]) for r in g["run_ids"])
        expect(rows.nth(j).locator('td[data-col="of-planner"]')).to_have_text(shares)
        planners = list(dict.fromkeys(f"{evs[str(r)]['baselines']['planner']['mean']:.3f}" for r in g["run_ids"]))
        expect(rows.nth(j).locator('td[data-col="planner"]')).to_have_text(" · ".join(planners))
    expect(page.locator("#compare-knows")).to_contain_text(f"planner: {PLANNER_KNOWS}")


def test_a_study_shows_the_share_of_the_planner_beside_every_variant(page, server, fig4a_study):
    st = server.get(f"/api/studies/{fig4a_study}")["results"]["studies"]["fig4a"]
    page.goto(f"{page.base}/#/studies?job={fig4a_study}")
    table = page.locator("#baselines-fig4a")
    expect(table.locator("thead")).to_contain_text("Of planner")
    expect(table.locator("thead")).to_contain_text(PLANNER_KNOWS)
    for v in st["variants"]:
        row = table.locator(f'tr[data-variant="{v["label"]}"]')
        assert v["planner_fraction"] is not None
        expect(row.locator('td[data-col="of-planner"]')).to_have_text(pct(v["planner_fraction"]))
        expect(row.locator('td[data-col="planner"]')).to_have_text(re.compile(rf"^{v['baselines']['planner']['mean']:.3f}"))


def test_a_sweep_shows_the_share_of_the_planner_beside_the_potential(page, server, tiny_sweep):
    res = server.get(f"/api/sweeps/{tiny_sweep}")["results"]
    page.goto(f"{page.base}/#/sweep/{tiny_sweep}")
    page.wait_for_selector("#sweep-table tbody tr", timeout=30000)
    expect(page.locator("#sweep-table thead")).to_contain_text("Of planner")
    for p in res["points"]:
        row = page.locator(f'#sweep-table tr[data-point="{p["label"]}"]')
        f = p["planner_fraction"]
        cell = row.locator('td[data-col="of-planner"]')
        expect(cell).to_contain_text(pct(f["mean"], 1))
        if f["ci95"]:
            expect(cell).to_contain_text(f"[{pct(f['ci95'][0], 1)}, {pct(f['ci95'][1], 1)}]")
        expect(row.locator('td[data-col="planner"]')).to_have_text(f"{p['baselines']['planner']['mean']:.3f}")


def test_search_ranks_by_planner_beside_potential_and_states_both_rhos(page, server, tiny_search):
    res = server.get(f"/api/searches/{tiny_search}")["results"]
    page.goto(f"{page.base}/#/search/{tiny_search}")
    rows = page.locator("#search-table tbody tr")
    expect(rows).to_have_count(len(res["ranked"]), timeout=60000)
    head = page.locator("#search-table thead")
    expect(head).to_contain_text("Planner")
    expect(head).to_contain_text("Planner rank")
    # every row's planner score (its first line; a CI line follows) and its rank, as the server ranked them
    planners = page.locator('#search-table tbody td[data-col="planner"]').all_inner_texts()
    ranks = page.locator('#search-table tbody td[data-col="planner-rank"]').all_inner_texts()
    assert [t.split("\n")[0] for t in planners] == [js_num(r["planner"], 4) for r in res["ranked"]]
    assert [int(t) for t in ranks] == [r["planner_rank"] for r in res["ranked"]]
    assert sorted(r["planner_rank"] for r in res["ranked"]) == list(range(1, len(res["ranked"]) + 1))
    heuristic = [r["planner_method"] != "exact" for r in res["ranked"]]
    expect(page.locator('#search-table td[data-col="planner"] [data-heuristic]')).to_have_count(sum(heuristic))
    sc = res["scatter"]
    rho = page.locator("#search-rho")
    expect(rho).to_contain_text("with the potential")
    expect(rho).to_contain_text("with the planner score")
    for r in (sc["spearman"], sc["spearman_planner"]):
        if r is not None:
            expect(rho).to_contain_text(f"ρ = {r:.2f}")
    expect(page.locator("#search-summary")).to_contain_text(PLANNER_KNOWS)
    # the scatter's horizontal axis: the potential, then on request the planner score of the same points
    page.wait_for_selector("#search-scatter .main-svg")

    def plotted():
        xs = page.evaluate("[...document.querySelector('#search-scatter').data].flatMap((t) => t.x)")
        ys = page.evaluate("[...document.querySelector('#search-scatter').data].flatMap((t) => t.y)")
        return sorted(zip(ys, xs, strict=True))

    pts = sc["points"]
    assert plotted() == sorted((q["score"], q["potential"]) for q in pts)
    page.select_option("#search-scatter-x", "planner")
    expect(page.locator("#search-scatter")).to_have_attribute("data-x", "planner")
    assert plotted() == sorted((q["score"], q["planner"]) for q in pts)
    expect(page.locator("#search-scatter .xtitle")).to_contain_text("planner score")


def test_search_labels_a_heuristic_planner(page, tiny_search):
    def handle(route):
        resp = route.fetch()
        body = resp.json()
        body["results"]["ranked"][0]["planner_method"] = "heuristic"
        route.fulfill(response=resp, body=json.dumps(body))
    page.route(f"**/api/searches/{tiny_search}", handle)
    page.goto(f"{page.base}/#/search/{tiny_search}")
    first = page.locator('#search-table tbody tr[data-rank="1"] td[data-col="planner"]')
    expect(first).to_contain_text("heuristic", timeout=60000)
    second = page.locator('#search-table tbody tr[data-rank="2"] td[data-col="planner"]')
    expect(second).not_to_contain_text("heuristic")
