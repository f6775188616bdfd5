"""The potential where an evaluation is shown (run page, compare, studies): the `optimum` row, every score's
`potential_fraction`, the potential's line; a heuristic potential labelled "heuristic (not a bound)"; and old
summaries without any of it drawn without them. The server's answers are altered on their way to the page
(page.route) to make the heuristic and the old cases."""

from __future__ import annotations

import json
import re

import pytest

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect

HEURISTIC = "heuristic (not a bound)"
EVALUATION = re.compile(r"/api/runs/\d+/evaluation(\?|$)")
COMPARE = re.compile(r"/api/compare\?")


def pct(f: float) -> str:
    return f"{100 * f:.0f}%"  # as the page's toFixed(0)


def altered(page, pattern, change):
    def handle(route):
        resp = route.fetch()
        body = resp.json()
        change(body)
        route.fulfill(response=resp, body=json.dumps(body))
    page.route(pattern, handle)


def as_heuristic(summary: dict):
    summary["potential"] = {**summary["potential"], "method": "heuristic", "states": None}


def as_old(summary: dict):
    """A summary from before the potential (and the planner): no optimum, no planner, no fractions."""
    summary.pop("potential", None)
    summary.pop("planner", None)
    summary["baselines"].pop("optimum", None)
    summary["baselines"].pop("planner", None)
    for s in [summary["team"], *summary["baselines"].values()]:
        s.pop("potential_fraction", None)
        s.pop("planner_fraction", None)


def test_run_page_shows_the_optimum_and_each_share_of_the_potential(page, server, trained):
    rid = trained[2]
    ev = server.get(f"/api/runs/{rid}/evaluation")["summary"]
    assert "optimum" in ev["baselines"] and ev["potential"]["method"] == "exact"
    page.goto(f"{page.base}/#/run/{rid}")
    page.wait_for_selector("#eval-hist .main-svg")
    rows = page.locator("#eval-summary tbody tr")
    expect(rows).to_have_count(1 + len(ev["baselines"]))  # the team, random, stay, worst, optimum, planner
    expect(rows.nth(1)).to_have_attribute("data-policy", "optimum")  # first of the baselines
    expect(page.locator("#eval-summary thead")).to_contain_text("Of potential")
    for policy, s in [("team", ev["team"]), *ev["baselines"].items()]:
        cell = page.locator(f'#eval-summary tr[data-policy="{policy}"] td[data-col="potential"]')
        expect(cell).to_have_text(pct(s["potential_fraction"]))
    expect(page.locator("#eval-potential")).to_contain_text(f"Potential {ev['potential']['value']:.3f} — exact")


def test_run_page_labels_a_heuristic_potential(page, trained):
    altered(page, EVALUATION, lambda b: as_heuristic(b["summary"]))
    page.goto(f"{page.base}/#/run/{trained[2]}")
    page.wait_for_selector("#eval-hist .main-svg")
    expect(page.locator("#eval-potential")).to_contain_text(HEURISTIC)
    expect(page.locator('#eval-summary tr[data-policy="optimum"] th .policy')).to_have_text(f"optimum, {HEURISTIC}")
    expect(page.locator('#eval-summary tr[data-policy="optimum"] th .knows')).to_have_text("knows the state")


def test_run_page_draws_an_old_summary_without_the_potential(page, trained):
    altered(page, EVALUATION, lambda b: (as_old(b["summary"]), b["baseline_trials"].pop("optimum", None),
                                         b["baseline_trials"].pop("planner", None)))
    page.goto(f"{page.base}/#/run/{trained[2]}")
    page.wait_for_selector("#eval-hist .main-svg")
    expect(page.locator("#eval-summary tbody tr")).to_have_count(4)
    expect(page.locator("#eval-summary thead")).not_to_contain_text("Of potential")
    expect(page.locator("#eval-summary thead")).not_to_contain_text("Of planner")
    expect(page.locator("#eval-potential")).to_have_count(0)


def test_compare_shows_the_potential_per_seed_and_labels_a_heuristic(page, server, trained):
    ids = ",".join(map(str, trained))

    def change(body):
        as_heuristic(body["evaluations"][str(trained[2])])
    altered(page, COMPARE, change)
    page.goto(f"{page.base}/#/compare?runs={ids}")
    page.wait_for_selector("#compare-summary tbody tr")
    evs = server.get(f"/api/compare?runs={ids}")["evaluations"]
    rows = page.locator("#compare-summary tbody tr")
    seeds = " · ".join(pct(evs[str(r)]["team"]["potential_fraction"]) for r in trained[:2])
    expect(rows.nth(0).locator('td[data-col="potential"]')).to_have_text(seeds)
    expect(page.locator("#compare-summary thead")).to_contain_text(f"Optimum, {HEURISTIC}")


def test_compare_draws_old_summaries_without_the_potential(page, trained):
    altered(page, COMPARE, lambda b: [as_old(e) for e in b["evaluations"].values() if e])
    page.goto(f"{page.base}/#/compare?runs={trained[0]},{trained[2]}")
    page.wait_for_selector("#compare-summary tbody tr")
    expect(page.locator("#compare-summary thead")).not_to_contain_text("Of potential")
    expect(page.locator("#compare-summary thead")).not_to_contain_text("Of planner")


@pytest.fixture
def study_job(fig4a_study):
    return fig4a_study


def test_studies_show_each_variant_beside_its_baselines_and_potential(page, server, study_job):
    st = server.get(f"/api/studies/{study_job}")["results"]["studies"]["fig4a"]
    page.goto(f"{page.base}/#/studies?job={study_job}")
    table = page.locator("#baselines-fig4a")
    expect(table.locator("tbody tr")).to_have_count(len(st["variants"]))
    for v in st["variants"]:
        row = table.locator(f'tr[data-variant="{v["label"]}"]')
        # the partial-credit mean first; the completion-only score follows in the same cell
        opt = v["baselines"]["optimum"]
        expect(row.locator('td[data-col="optimum"]')).to_have_text(re.compile(rf"^{opt['mean']:.3f}"))
        expect(row.locator('td[data-col="potential"]')).to_have_text(pct(v["potential_fraction"]))
        expect(row).to_contain_text("exact")


def test_studies_label_a_heuristic_potential_and_draw_old_results(page, study_job):
    def heuristic(body):
        for v in body["results"]["studies"]["fig4a"]["variants"]:
            v["potential"] = {**v["potential"], "method": "heuristic"}
    altered(page, f"**/api/studies/{study_job}", heuristic)
    page.goto(f"{page.base}/#/studies?job={study_job}")
    table = page.locator("#baselines-fig4a")
    expect(table.locator("thead")).to_contain_text(f"optimum, {HEURISTIC}")
    expect(table.locator("tbody tr").first).to_contain_text(HEURISTIC)

    page.unroute(f"**/api/studies/{study_job}")

    def old(body):
        for v in body["results"]["studies"]["fig4a"]["variants"]:
            v["baselines"] = {}
            v.pop("potential", None)
            v.pop("potential_fraction", None)
    altered(page, f"**/api/studies/{study_job}", old)
    page.reload()
    page.wait_for_selector("#claims-table tbody tr", timeout=30000)
    expect(page.locator("#baselines-fig4a")).to_have_count(0)
    expect(page.locator("#sweep-fig4a")).to_be_visible()
