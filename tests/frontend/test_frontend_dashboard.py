"""The dashboard in headless Chromium against a real `htlab serve`: compose a team, launch and watch a tiny
training job, see its curve hold data, cancel a running job without losing the zoom of its live curve, sort
and filter runs, compare two configurations, download CSVs and check them against the API's JSON; the run,
studies and model pages; theme and keyboard. Every test fails on a console error or a request leaving the
server (see conftest.py), and writes 1280x800 screenshots to tests/frontend/screenshots/."""

from __future__ import annotations

import csv
import io
import math
import re
import time
from pathlib import Path

import pytest
from dash_helpers import shot, tiny_train

pytestmark = pytest.mark.browser

expect = pytest.importorskip("playwright.sync_api").expect


def read_csv(download) -> list[dict]:
    return list(csv.DictReader(io.StringIO(Path(download.path()).read_text())))


def num(s: str):
    return None if s == "" else float(s)


def open_view(page, hash_: str, ready: str, state: str = "visible"):
    page.goto(f"{page.base}/{hash_}")
    page.wait_for_selector(ready, timeout=20000, state=state)


def wait_until(fn, timeout: float = 10.0):
    deadline = time.time() + timeout
    while not fn():
        if time.time() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.1)


def chart_points(page, sel: str, trace: int = 0) -> int:
    return page.evaluate(f"(() => {{ const el = document.querySelector({sel!r}); "
                         f"return el && el.data ? el.data[{trace}].x.length : -1; }})()")


def test_compose_invalid_value_is_marked_at_the_field(page):
    open_view(page, "#/compose", "#team-table tbody tr")
    fire = page.locator('input[data-field="team.agents[1].fire"]')
    fire.fill("7")
    page.watch.allow(r"status of 422")  # the server's validation answer, asked for here
    page.click("#launch-train")
    err = page.locator('.field-error[data-error-for="config.team.agents[1].fire"]')
    expect(err).to_have_text("must be an integer in 0..5, got 7")
    expect(fire).to_have_class(re.compile(r"\binvalid\b"))
    expect(fire).to_have_attribute("aria-invalid", "true")
    expect(page.locator("#launch-error")).to_contain_text("config.team.agents[1].fire: must be an integer in 0..5")
    expect(fire).to_be_focused()
    shot(page, "compose-invalid", at="#team-card")
    fire.fill("3")  # fixing the value clears the mark
    expect(err).to_have_count(0)
    expect(fire).not_to_have_class(re.compile(r"\binvalid\b"))

    # a scenario field, checked by the core after merging: the message names the allowed range
    page.fill('[data-field="scenario.auxiliary"]', "5")
    page.click("#launch-train")
    expect(page.locator('.field-error[data-error-for="config.scenario.auxiliary"]')).to_contain_text("0..2")
    assert page.evaluate("location.hash") == "#/compose"  # nothing was launched


def test_compose_team_launch_and_watch_it_train(page, server):
    open_view(page, "#/compose", "#team-table tbody tr")
    page.select_option("#preset-select", "fig4-nh2-noisy")
    page.click("#load-preset")
    rows = page.locator("#team-table tbody tr")
    expect(rows).to_have_count(3)
    expect(page.locator("#homogeneity")).to_contain_text("Heterogeneous: fire, rescue, decision model")
    expect(page.locator('#team-table tfoot td[data-mean="fire"]')).to_have_text("2")

    # duplicate the strong agent, remove the first: capabilities 1, 4, 4 -> mean 3
    page.click('button[aria-label="Duplicate agent 3"]')
    expect(rows).to_have_count(4)
    expect(page.locator('input[data-field="team.agents[3].name"]')).to_be_focused()  # on the copy
    page.click('button[aria-label="Remove agent 1"]')
    expect(rows).to_have_count(3)
    expect(page.get_by_role("button", name="Remove agent 1")).to_be_focused()  # focus stays in the table
    expect(page.locator('#team-table tfoot td[data-mean="fire"]')).to_have_text("3")

    # make it homogeneous: every agent 2/2/2/2, rational
    for i in range(3):
        for k in ("fire", "rescue"):
            page.fill(f'input[data-field="team.agents[{i}].{k}"]', "2")
        page.select_option(f'select[data-field="team.agents[{i}].decision"]', "rational")
    expect(page.locator("#homogeneity")).to_have_text("Homogeneous team")
    page.select_option('select[data-field="team.agents[0].decision"]', "noisy")
    expect(page.locator('input[data-field="team.agents[0].theta"]')).to_have_value("5")
    page.fill('input[data-field="team.agents[0].theta"]', "2.5")
    page.fill('input[data-field="team.agents[1].fire"]', "4")
    expect(page.locator("#homogeneity")).to_contain_text("Heterogeneous: fire, decision model")

    page.fill('[data-field="scenario.horizon"]', "10")
    page.fill('[data-field="episodes"]', "40")
    page.fill('[data-field="seeds"]', "2")
    page.fill('[data-field="evaluation.trials"]', "40")
    page.fill('[data-field="label"]', "ui-team")
    expect(page.locator("#launch-train-top")).to_have_text("Train 2 seeds")
    expect(page.locator("#launch-plan")).to_contain_text("0–1 (2 jobs)")
    shot(page, "compose")

    page.click("#launch-train-top")
    page.wait_for_url(re.compile(r"#/jobs\?job=\d+"), timeout=20000)
    job_id = int(re.search(r"job=(\d+)", page.url).group(1))
    row = page.locator(f'#jobs-table tr[data-job="{job_id}"]')
    expect(row).to_be_visible()
    expect(row).to_have_attribute("data-status", "succeeded", timeout=90000)
    page.wait_for_function("(document.querySelector('#job-curve') || {dataset: {}}).dataset.points === '40'",
                           timeout=20000)
    assert chart_points(page, "#job-curve", 1) == 40  # the smoothed system score, one point per episode
    expect(page.locator("#job-detail-card")).to_contain_text("succeeded")

    job = server.get(f"/api/jobs/{job_id}")
    run = server.get(f"/api/runs/{job['run_id']}")
    cfg = run["config"]
    assert run["label"] == "ui-team" and cfg["episodes"] == 40 and cfg["scenario"]["horizon"] == 10
    agents = [(a["fire"], a["rescue"], a["theta"]) for a in cfg["team"]["agents"]]
    assert agents == [(2, 2, 2.5), (4, 2, None), (2, 2, None)]
    both = server.get("/api/jobs?kind=train&limit=5")["items"]
    assert sorted(j["request"]["config"]["seed"] for j in both if j["request"].get("label") == "ui-team") == [0, 1]
    server.wait_job(job_id + 1)
    expect(page.locator(f'#jobs-table tr[data-job="{job_id + 1}"]')).to_have_attribute("data-status", "succeeded")
    shot(page, "jobs")


def test_running_job_progress_live_curve_keeps_zoom_and_cancel(page, server):
    job = server.post("/api/jobs", {**tiny_train("fig4-nh1", 9, episodes=20000), "label": "long"})
    deadline = time.time() + 60
    while server.get(f"/api/jobs/{job['id']}")["episodes_done"] < 20 and time.time() < deadline:
        time.sleep(0.2)
    open_view(page, f"#/jobs?job={job['id']}", f'#jobs-table tr[data-job="{job["id"]}"]')
    row = page.locator(f'#jobs-table tr[data-job="{job["id"]}"]')
    expect(row).to_have_attribute("data-status", "running")
    page.wait_for_function("Number((document.querySelector('#job-curve') || {dataset: {}}).dataset.points) > 0")
    bar = row.locator('[role="progressbar"]')
    assert 0 <= int(bar.get_attribute("aria-valuenow")) < 100
    # the user zooms in; the curve keeps growing and the zoom stays
    page.evaluate("Plotly.relayout(document.querySelector('#job-curve'), {'xaxis.range': [0, 10]})")
    n0 = chart_points(page, "#job-curve", 1)
    page.wait_for_function(f"document.querySelector('#job-curve').data[1].x.length > {n0 + 20}", timeout=30000)
    assert page.evaluate("document.querySelector('#job-curve').layout.xaxis.range") == [0, 10]
    xs = page.evaluate("document.querySelector('#job-curve').data[1].x")
    assert xs == list(range(len(xs)))  # appended in order, nothing lost or doubled
    expect(row.locator("td").nth(6)).not_to_have_text("—")  # time left
    expect(row.locator("td").nth(5)).to_have_text(re.compile(r"\d+s"))  # elapsed
    shot(page, "jobs-running")
    row.get_by_role("button", name=f"Cancel job {job['id']}").click()
    expect(row).to_have_attribute("data-status", "cancelled", timeout=20000)
    assert server.get(f"/api/jobs/{job['id']}")["status"] == "cancelled"


def test_runs_table_sort_filter_select_and_compare(page, server, trained):
    open_view(page, "#/runs", "#runs-table tbody tr")
    runs = server.get("/api/runs?limit=500")["items"]
    rows = page.locator("#runs-table tbody tr")
    expect(rows).to_have_count(len(runs))
    page.click('button[data-sort="seed"]')
    expect(page.locator('th:has(button[data-sort="seed"])')).to_have_attribute("aria-sort", "descending")
    seeds = [int(s) for s in page.locator("#runs-table tbody tr td:nth-child(6)").all_inner_texts()]
    assert seeds == sorted(seeds, reverse=True)
    page.click('button[data-sort="seed"]')
    expect(page.locator('th:has(button[data-sort="seed"])')).to_have_attribute("aria-sort", "ascending")
    page.fill("#runs-search", "fig4-nh2")
    expect(rows).to_have_count(sum("fig4-nh2" in (r["label"] + r["preset"]) for r in runs))
    expect(page.locator("#runs-table")).to_contain_text("F 1·1·4")  # the team column, from the run's config
    page.fill("#runs-search", "")
    assert "sort=seed" in page.url  # the table's state is in the link
    shot(page, "runs")
    for rid in trained:
        page.check(f'#runs-table input[data-run="{rid}"]')
    expect(page.locator("#compare-selected")).to_have_text("Compare 3 runs")
    page.click("#compare-selected")
    page.wait_for_url(re.compile(r"#/compare\?runs="))
    assert sorted(int(x) for x in re.search(r"runs=([\d,]+)", page.url).group(1).split(",")) == sorted(trained)
    expect(page.locator("#compare-chips .chip")).to_have_count(3)


def test_compare_groups_seeds_smooths_and_keeps_state_in_the_url(page, server, trained):
    ids = ",".join(map(str, trained))
    open_view(page, f"#/compare?runs={ids}", "#curve-system_score .main-svg")
    summary = page.locator("#compare-summary tbody tr")
    expect(summary).to_have_count(2)  # the two fig4-nh1 seeds are one configuration
    expect(summary.first).to_contain_text("fig4-nh1 (2 seeds)")
    # raw, band (2 traces) and mean: for the seeds (std across them), and for the single run (rolling std)
    assert page.evaluate("document.querySelector('#curve-system_score').data.length") == 8
    assert page.evaluate("document.querySelector('#curve-belief_reward').data.length") == 8
    page.wait_for_selector("#compare-hist .main-svg")
    page.wait_for_selector("#bars-score .main-svg")
    assert page.evaluate("document.querySelector('#compare-hist').data.length") == 2
    before = page.evaluate("document.querySelector('#curve-system_score').data[3].y")
    page.locator("#smooth").fill("5")
    page.wait_for_function("location.hash.includes('smooth=5')")
    wait_until(lambda: page.evaluate("document.querySelector('#curve-system_score').data[3].y") != before)
    shot(page, "compare")
    shot(page, "compare-evaluation", at="#card-hist")

    page.uncheck("#group-seeds")
    expect(summary).to_have_count(3)
    page.select_option("#metric", "belief")
    expect(page.locator("#curve-system_score")).to_have_count(0)
    assert "group=0" in page.url and "metric=belief" in page.url
    page.reload()  # the link reopens the same view
    page.wait_for_selector("#curve-belief_reward .main-svg")
    expect(page.locator("#smooth")).to_have_value("5")
    expect(page.locator("#group-seeds")).not_to_be_checked()
    expect(page.locator("#metric")).to_have_value("belief")
    expect(summary).to_have_count(3)


def test_csv_downloads_match_the_api(page, server, trained):
    ids = ",".join(map(str, trained))
    open_view(page, f"#/compare?runs={ids}&smooth=10", "#curve-system_score .main-svg")
    with page.expect_download() as dl:
        page.click("#card-system_score a.csv")
    assert dl.value.suggested_filename.startswith("htlab-compare-runs-")
    rows = read_csv(dl.value)
    api = server.get(f"/api/compare?runs={ids}&window=10")
    assert len(rows) == len(api["episode"]) > 0
    assert [int(r["episode"]) for r in rows] == api["episode"]
    for s in api["series"]:
        rid = s["run_id"]
        assert [num(r[f"run{rid}_system_score"]) for r in rows] == s["system_score"]
        assert [num(r[f"run{rid}_belief_reward"]) for r in rows] == s["belief_reward"]
        for r, m in zip(rows, s["system_score_mean"], strict=True):
            assert (m is None and r[f"run{rid}_system_score_mean10"] == "") or math.isclose(
                float(r[f"run{rid}_system_score_mean10"]), m, rel_tol=1e-12)

    # the summary table's file: the single-run row equals the API's evaluation
    with page.expect_download() as dl:
        page.click("#card-summary .card-h .csv")  # the server's summary table (compare.csv?table=summary)
    rows = read_csv(dl.value)
    assert len(rows) == 2
    single = trained[2]
    ev = server.get(f"/api/runs/{single}/evaluation")["summary"]["team"]
    row = next(r for r in rows if r["runs"] == str(single))
    assert math.isclose(float(row["mean_score"]), ev["mean"], rel_tol=1e-12)
    assert math.isclose(float(row["failure_rate"]), ev["failure_rate"], rel_tol=1e-12)
    assert int(row["trials"]) == ev["trials"]

    with page.expect_download() as dl:
        page.click("#card-hist .card-h button.csv")
    rows = read_csv(dl.value)
    trials = server.get(f"/api/runs/{single}/evaluation")["trials"]
    mine = [r for r in rows if r["run_id"] == str(single)]
    assert [float(r["score"]) for r in mine] == [t["score"] for t in trials]
    assert [r["failed"] == "true" for r in mine] == [t["failed"] for t in trials]


def test_run_page_curve_evaluation_and_evaluate_again(page, server, trained):
    rid = trained[2]
    open_view(page, f"#/run/{rid}", "#eval-hist .main-svg")
    page.wait_for_function("document.querySelector('#run-curve').dataset.points === '30'")
    assert chart_points(page, "#run-curve", 0) == 30
    summary = server.get(f"/api/runs/{rid}/evaluation")["summary"]
    # the team and every baseline the server evaluated (random, stay, worst; optimum where the potential exists)
    expect(page.locator("#eval-summary tbody tr")).to_have_count(1 + len(summary["baselines"]))
    assert len(summary["baselines"]) >= 3
    expect(page.locator("#run-stats")).to_contain_text("95% CI")
    shot(page, "run")
    with page.expect_download() as dl:
        page.click("#curve-card a.csv")
    rows = read_csv(dl.value)
    curve = server.get(f"/api/runs/{rid}/curve")["points"]
    assert [float(r["system_score"]) for r in rows] == [p["system_score"] for p in curve]

    page.fill('#evaluate-card input[data-field="trials"]', "25")
    page.check("#evaluate-card input[type=checkbox]")
    page.click("#launch-evaluate")
    expect(page.locator("#evaluate-card")).to_contain_text("succeeded", timeout=60000)
    expect(page.locator("#eval-card")).to_contain_text("25 trials", timeout=15000)
    expect(page.locator("#eval-card")).to_contain_text("heavy start")


def test_studies_page_runs_a_study_and_shows_figures_and_claims(page, server):
    open_view(page, "#/studies", "#study-name option", state="attached")
    page.select_option("#study-name", "fig4a")
    page.fill("#study-episodes", "20")
    page.fill("#study-seeds", "1")
    page.fill("#study-trials", "30")
    page.click("#launch-study")
    expect(page.locator("#study-list button.item").first).to_be_visible()
    # the launched job is selected (other tests' finished studies may have been on show before)
    job = page.wait_for_function("(location.hash.match(/job=(\\d+)/) || [])[1]")
    page.wait_for_selector(f'#claims a.csv[href="/api/studies/{job}/claims.csv"]', timeout=120000)
    page.wait_for_selector("#claims-table tbody tr")
    page.wait_for_selector("#study-content .main-svg")
    expect(page.locator("#study-content")).to_contain_text("Fig. 4a")
    n_claims = len(server.get(f"/api/studies/{job}")["results"]["claims"])
    expect(page.locator("#claims-table tbody tr")).to_have_count(n_claims)
    page.wait_for_function("document.querySelectorAll('#study-content .js-plotly-plot').length >= 5")
    shot(page, "studies")
    shot(page, "studies-sweep", at="#sweep-fig4a")
    shot(page, "studies-claims", at="#claims")
    with page.expect_download() as dl:
        page.click("#claims .card-h a.csv")
    assert len(read_csv(dl.value)) == n_claims


def test_model_page_heatmaps(page, server):
    open_view(page, "#/model?preset=fig4-nh1", "#model-fire .main-svg")
    page.wait_for_selector("#model-comm .main-svg")
    m = server.get("/api/model?preset=fig4-nh1")
    z = page.evaluate("document.querySelector('#model-fire .js-plotly-plot').data[0].z")  # k = 2, no neighbour
    entry = next(e for e in m["transition"]["fire"] if e["joint_capability"] == 2 and not e["neighbour_burning"])
    assert z == entry["matrix"]
    page.locator("#model-fire input[type=range]").fill("0")
    page.locator("#model-fire input[type=checkbox]").check()
    expect(page.locator("#model-fire h3").first).to_contain_text("capability 0, a neighbour burning")
    entry = next(e for e in m["transition"]["fire"] if e["joint_capability"] == 0 and e["neighbour_burning"])
    fire_z = "document.querySelector('#model-fire .js-plotly-plot').data[0].z"
    wait_until(lambda: page.evaluate(fire_z) == entry["matrix"])
    shot(page, "model")
    with page.expect_download() as dl:
        page.click("#model-comm .card-h button.csv")
    rows = read_csv(dl.value)
    want = [(c["comm"], c["intact"]) for c in m["communication"]]
    assert [(int(r["comm"]), float(r["intact"])) for r in rows] == want


@pytest.mark.dark
def test_dark_theme_and_labelled_keyboard_controls(page, server, trained):
    open_view(page, "#/compose", "#team-table tbody tr")
    assert page.evaluate("document.documentElement.dataset.theme") == "dark"  # follows the system preference
    # every control is labelled
    unlabelled = page.evaluate("""[...document.querySelectorAll('main input, main select, main button, header button')]
      .filter(el => !(el.labels && el.labels.length) && !el.getAttribute('aria-label')
                    && !el.getAttribute('aria-labelledby') && !(el.tagName === 'BUTTON' && el.textContent.trim()))
      .map(el => el.outerHTML.slice(0, 120))""")
    assert unlabelled == []
    # keyboard: add an agent with Enter, then the focus is on its first capability
    page.focus("#add-agent")
    page.keyboard.press("Enter")
    expect(page.locator("#team-table tbody tr")).to_have_count(4)
    expect(page.locator('input[data-field="team.agents[3].fire"]')).to_be_focused()
    page.keyboard.press("ArrowUp")  # number inputs step with the arrow keys
    expect(page.locator('input[data-field="team.agents[3].fire"]')).to_have_value("3")
    shot(page, "compose-dark")

    ids = ",".join(map(str, trained))
    open_view(page, f"#/compare?runs={ids}", "#bars-score .main-svg")
    font = page.evaluate("document.querySelector('#curve-system_score').layout.font.color")
    muted = page.evaluate("getComputedStyle(document.documentElement).getPropertyValue('--muted').trim()")
    assert font == muted
    shot(page, "compare-dark")
    # switch to light: charts restyle in place, the choice survives a reload
    page.click("#theme-toggle")
    assert page.evaluate("document.documentElement.dataset.theme") == "light"
    muted = page.evaluate("getComputedStyle(document.documentElement).getPropertyValue('--muted').trim()")
    page.wait_for_function(f"document.querySelector('#curve-system_score').layout.font.color === {muted!r}")
    page.reload()
    page.wait_for_selector("#curve-system_score .main-svg")
    assert page.evaluate("document.documentElement.dataset.theme") == "light"
    # a sortable header is a button: Enter sorts
    open_view(page, "#/runs", "#runs-table tbody tr")
    page.focus('button[data-sort="label"]')
    page.keyboard.press("Enter")
    expect(page.locator('th:has(button[data-sort="label"])')).to_have_attribute("aria-sort", "ascending")
    page.focus(f'#runs-table input[data-run="{trained[0]}"]')
    page.keyboard.press("Space")
    expect(page.locator("#compare-selected")).to_have_text("Compare 1 run")


def test_compare_draws_the_servers_statistics(page, server, trained):
    """The page computes no statistic: its curves, bands, bars and summary are GET /api/compare's groups."""
    ids = ",".join(map(str, trained))
    open_view(page, f"#/compare?runs={ids}&smooth=7", "#bars-completion .main-svg")
    api = server.get(f"/api/compare?runs={ids}&window=7")
    groups = api["groups"]
    assert [len(g["run_ids"]) for g in groups] == [2, 1]
    traces = page.evaluate("document.querySelector('#curve-system_score').data.map(t => t.y)")
    assert len(traces) == 4 * len(groups)
    for j, g in enumerate(groups):
        c = g["curves"]["system_score"]
        raw, upper, lower, mean = traces[4 * j: 4 * j + 4]
        assert raw == c["raw_mean"] and mean == c["mean"]
        for u, lo, m, sd in zip(upper, lower, c["mean"], c["std"], strict=True):
            assert (u is None and m is None) or (math.isclose(u, m + sd) and math.isclose(lo, m - sd))
    bars = page.evaluate("document.querySelector('#bars-score').data[0]")
    assert bars["y"] == [g["summary"]["score"]["mean"] for g in groups]
    assert bars["error_y"]["array"] == pytest.approx([g["summary"]["score"]["ci95"][1] - g["summary"]["score"]["mean"]
                                                      for g in groups])
    rows = page.locator("#compare-summary tbody tr")
    expect(rows).to_have_count(len(groups))
    for j, g in enumerate(groups):
        expect(rows.nth(j).locator("td").nth(3)).to_have_text(f"{g['summary']['score']['mean']:.3f}")
    # ungrouped: one group per run, as the server groups them
    page.uncheck("#group-seeds")
    expect(rows).to_have_count(len(trained))
    assert server.get(f"/api/compare?runs={ids}&group=false")["groups"][0]["run_ids"] == [trained[0]]
