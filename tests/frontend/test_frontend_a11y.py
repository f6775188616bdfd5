"""Accessibility of every dashboard view, in the light and the dark theme, with a populated database (three
trained and evaluated runs, their jobs, a compare of two configurations, a finished study).

axe-core 4 (the npm package's axe.min.js, installed by `make node-deps`) is injected into each view and the test
fails on any serious or critical violation. axe does not judge text drawn in SVG, so the text plotly draws
(ticks, axis titles, legends, chart titles, annotations, hover labels and heatmap cell labels) is measured here
against what it is drawn on. A keyboard-only test composes a team and launches a job without the mouse."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
from dash_helpers import shot, tab_to

pytestmark = pytest.mark.browser
expect = pytest.importorskip("playwright.sync_api").expect

REPO = Path(__file__).resolve().parents[2]
AXE = Path(os.environ.get("HTLAB_AXE") or REPO / "node_modules" / "axe-core" / "axe.min.js")
THEMES = ["light", "dark"]
VIEWS = ["compose", "jobs", "runs", "run", "replay", "compare", "studies", "model", "sweep", "search-new", "search"]


@pytest.fixture(scope="module")
def axe_source() -> str:
    if not AXE.is_file():
        if os.environ.get("HTLAB_AXE"):  # set by `make test`: the install step must have put it there
            pytest.fail(f"axe-core is missing at {AXE}")
        pytest.skip(f"axe-core is missing at {AXE} (make node-deps)")
    return AXE.read_text()


@pytest.fixture
def study(fig4a_study):
    return fig4a_study


@pytest.fixture
def themed_page(page, request):
    """The page fixture with the theme of the test's `theme` parameter chosen as a user would (stored choice)."""
    theme = request.node.callspec.params["theme"]
    page.context.add_init_script(f"try {{ localStorage.setItem('htlab.theme', '{theme}'); }} catch (e) {{}}")
    return page


def charts_drawn(page, at_least: int = 1):
    page.wait_for_function(f"""(() => {{ const cs = [...document.querySelectorAll('main .js-plotly-plot')];
        return cs.length >= {at_least} && cs.every(c => c.querySelector('.main-svg')); }})()""", timeout=60000)
    page.wait_for_timeout(300)  # plotly's transitions and resize


def open_view(page, view: str, trained: list[int], study: int):
    """Go to `view` and wait until its data and charts are drawn."""
    base = page.base
    if view == "compose":
        page.goto(f"{base}/#/compose")
        page.wait_for_selector("#team-table tbody tr")
        charts_drawn(page)
    elif view == "jobs":
        jobs = page.context.request.get(f"{base}/api/jobs?kind=train&limit=200").json()["items"]
        job = next(j for j in jobs if j["run_id"] == trained[0])
        page.goto(f"{base}/#/jobs?job={job['id']}")
        page.wait_for_selector(f'#jobs-table tr[data-job="{job["id"]}"]')
        page.wait_for_function("Number((document.querySelector('#job-curve') || {dataset: {}}).dataset.points) > 0")
        charts_drawn(page)
    elif view == "runs":
        page.goto(f"{base}/#/runs")
        page.wait_for_selector("#runs-table tbody tr")
        page.wait_for_function("![...document.querySelectorAll('#runs-table tbody td')]"
                               ".some(td => td.textContent === '…')")  # every run's team and scenario shown
    elif view == "run":
        page.goto(f"{base}/#/run/{trained[2]}")
        page.wait_for_selector("#eval-hist .main-svg", timeout=30000)
        charts_drawn(page, 2)
    elif view == "replay":  # a step with messages heard and beliefs formed (no plotly chart on this view)
        page.goto(f"{base}/#/replay/{trained[0]}?trial=2&policy=team&t=3")
        page.wait_for_selector('[data-view="replay"][data-t="3"] .rp-agent-card table.rp-belief', timeout=30000)
    elif view == "compare":
        page.goto(f"{base}/#/compare?runs={trained[0]},{trained[2]}")
        page.wait_for_selector("#bars-completion .main-svg", timeout=30000)
        charts_drawn(page, 6)
    elif view == "studies":
        page.goto(f"{base}/#/studies?job={study}")
        page.wait_for_selector("#claims-table tbody tr", timeout=30000)
        page.wait_for_selector("#robustness-table tbody tr")  # the fixture ran under a variant too
        charts_drawn(page, 5)
    elif view == "sweep":  # the tiny_sweep fixture's grid: heatmaps with cell labels, curves, the table
        page.goto(f"{base}/#/sweep/{page.sweep_job}")
        page.wait_for_selector("#sweep-table tbody tr", timeout=30000)
        charts_drawn(page, 5)
    elif view == "search-new":  # composing a search: the form and the server's count before launch
        page.goto(f"{base}/#/search")
        page.wait_for_selector("#search-admissible", timeout=30000)
    elif view == "search":  # the tiny_search fixture: the ranked table, the scatter and the Pareto chart
        page.goto(f"{base}/#/search/{page.search_job}")
        page.wait_for_selector("#search-table tbody tr", timeout=30000)
        charts_drawn(page, 2)
    elif view == "model":
        page.goto(f"{base}/#/model?preset=fig4-nh1")
        page.wait_for_selector("#model-initial .main-svg", timeout=30000)
        charts_drawn(page, 6)
    else:
        raise AssertionError(view)


def run_axe(page, source: str) -> list[dict]:
    """axe.run on the whole document: its violations as {id, impact, help, nodes: [{target, summary}]}."""
    page.evaluate(source + "\n;0")  # through the debugger, so the page's CSP does not refuse it
    return page.evaluate("""async () => {
        const r = await axe.run(document, { resultTypes: ['violations'] });
        return r.violations.map(v => ({ id: v.id, impact: v.impact, help: v.help,
            nodes: v.nodes.map(n => ({ target: n.target.join(' '), summary: n.failureSummary })) }));
    }""")


def describe(violations: list[dict]) -> str:
    lines = []
    for v in violations:
        lines.append(f"{v['impact']} {v['id']} ({len(v['nodes'])} nodes): {v['help']}")
        lines += [f"    {n['target']}: {(n['summary'] or '').splitlines()[-1].strip()}" for n in v["nodes"][:6]]
    return "\n".join(lines)


# Contrast of the text plotly draws. Each text element's fill (and opacity) against the colour under it: the cell
# of a heatmap for its labels, the hover label's box for hover text, otherwise the chart's background (the card).
CHART_TEXT = r"""() => {
  const rgb = (s) => { const m = s.match(/rgba?\(([^)]+)\)/); if (!m) return null;
    const p = m[1].split(',').map(Number); return [p[0], p[1], p[2], p.length > 3 ? p[3] : 1]; };
  const lin = (c) => { c /= 255; return c <= 0.03928 ? c / 12.92 : ((c + 0.055) / 1.055) ** 2.4; };
  const lum = ([r, g, b]) => 0.2126 * lin(r) + 0.7152 * lin(g) + 0.0722 * lin(b);
  const over = (fg, bg) => [0, 1, 2].map((i) => fg[i] * fg[3] + bg[i] * (1 - fg[3]));
  const ratio = (a, b) => { const [x, y] = [lum(a), lum(b)].sort((p, q) => q - p); return (x + 0.05) / (y + 0.05); };
  const cardBg = (el) => {
    for (let e = el; e; e = e.parentElement) {
      const c = rgb(getComputedStyle(e).backgroundColor);
      if (c && c[3] > 0.99) return c;
    }
    return [255, 255, 255, 1];
  };
  const out = [];
  for (const chart of document.querySelectorAll('main .js-plotly-plot')) {
    const bg = cardBg(chart);
    for (const t of chart.querySelectorAll('svg text')) {
      if (!t.textContent.trim() || t.closest('.modebar') || t.getBBox().width === 0) continue;
      const cs = getComputedStyle(t);
      if (cs.visibility === 'hidden' || cs.display === 'none') continue;
      let fg = rgb(cs.fill);
      if (!fg) continue;
      let op = 1; for (let e = t; e && e !== chart; e = e.parentElement) op *= Number(getComputedStyle(e).opacity || 1);
      fg = [fg[0], fg[1], fg[2], fg[3] * op];
      let under = bg;
      const hover = t.closest('.hovertext, .hoverlayer g');
      const box = hover && hover.querySelector('path');
      if (box) { const f = rgb(getComputedStyle(box).fill); if (f) under = over(f, bg); }
      const cell = t.closest('.heatmaplayer, .textpoint') ? cellColour(chart, t) : null;
      if (cell) under = cell;
      const r = ratio(over(fg, under), under);
      const where = chart.id || chart.closest('[id]').id;
      if (r < 4.5) out.push(`${where}: "${t.textContent.slice(0, 30)}" ${r.toFixed(2)}:1`);
    }
  }
  return out;
  function cellColour(chart, t) {
    // a label drawn over a heatmap: the colour of the cell under its centre, from plotly's own colour scale
    const ft = chart._fullData.find((d) => d.type === 'heatmap');
    if (!ft) return null;
    // plotly's point data: on category axes x and y are the cell's column and row (heatmap labels are a text trace)
    const g = t.closest('.textpoint');
    const d = g ? g.__data__ : null;
    if (!d) return null;
    const row = ft.z[d.y], xi = d.x;
    if (!row || row[xi] === undefined || row[xi] === null) return null;
    const u = Math.max(0, Math.min(1, (row[xi] - ft.zmin) / (ft.zmax - ft.zmin)));
    const cs = ft.colorscale;
    let k = 1;
    while (k < cs.length - 1 && cs[k][0] < u) k++;
    const [u0, c0] = cs[k - 1], [u1, c1] = cs[k];
    const a = rgb(toRgb(c0)), c = rgb(toRgb(c1)), w = u1 > u0 ? (u - u0) / (u1 - u0) : 0;
    return [0, 1, 2].map((i) => a[i] + (c[i] - a[i]) * w);
  }
  function toRgb(c) { const d = document.createElement('span'); d.style.color = c; document.body.append(d);
    const v = getComputedStyle(d).color; d.remove(); return v; }
}"""


def hover_first_point(page):
    """Hover the first chart's plot area, so its hover label is drawn (and measured)."""
    box = page.locator("main .js-plotly-plot .nsewdrag").first.bounding_box()
    if box:
        page.mouse.move(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.5)
        page.wait_for_timeout(200)


@pytest.mark.parametrize("theme", THEMES)
@pytest.mark.parametrize("view", VIEWS)
def test_view_has_no_serious_axe_violation_and_readable_chart_text(themed_page, axe_source, trained, study,
                                                                     tiny_sweep, tiny_search, view, theme):
    page = themed_page
    page.sweep_job = tiny_sweep
    page.search_job = tiny_search
    open_view(page, view, trained, study)
    assert page.evaluate("document.documentElement.dataset.theme") == theme
    shot(page, f"a11y-{view}-{theme}")
    violations = run_axe(page, axe_source)
    bad = [v for v in violations if v["impact"] in ("serious", "critical")]
    assert not bad, f"{view}, {theme} theme:\n{describe(bad)}"
    low = page.evaluate(CHART_TEXT)
    assert not low, f"{view}, {theme} theme: chart text below 4.5:1:\n" + "\n".join(low)
    if page.locator("main .js-plotly-plot .nsewdrag").count():
        hover_first_point(page)
        low = page.evaluate(CHART_TEXT)
        assert not low, f"{view}, {theme} theme: hover text below 4.5:1:\n" + "\n".join(low)


def focused(page) -> str:
    return page.evaluate("document.activeElement.outerHTML.slice(0, 160)")


def test_keyboard_only_compose_and_launch(page, server):
    # five agents are beyond what a request computes: the live estimate's POST /api/potential is a 422 with
    # as_job (the box then offers the job), which the browser logs
    page.watch.allow(r"Failed to load resource: the server responded with a status of 422 .*/api/potential")
    page.goto(f"{page.base}/#/compose")
    page.wait_for_selector("#team-table tbody tr")
    rows = page.locator("#team-table tbody tr")
    n0 = rows.count()
    # the first Tab reaches the skip link, which moves focus into the page
    page.keyboard.press("Tab")
    expect(page.locator("a.skip")).to_be_focused()
    page.keyboard.press("Enter")
    expect(page.locator("#main")).to_be_focused()

    # add an agent: focus lands on its first capability, typed with the keyboard
    tab_to(page, "el => el.id === 'add-agent'")
    ring = page.evaluate("(() => { const s = getComputedStyle(document.activeElement); "
                         "return [s.outlineStyle, parseFloat(s.outlineWidth)]; })()")
    assert ring[0] != "none" and ring[1] >= 2, f"no visible focus ring on a focused button: {ring}"
    page.keyboard.press("Enter")
    expect(rows).to_have_count(n0 + 1)
    last = n0  # 0-based index of the new agent
    expect(page.locator(f'input[data-field="team.agents[{last}].fire"]')).to_be_focused()
    page.keyboard.press("Control+a")
    page.keyboard.type("4")
    expect(page.locator('#team-table tfoot td[data-mean="fire"]')).not_to_have_text("")

    # duplicate it: focus moves to the copy's name
    tab_to(page, f"el => el.getAttribute('aria-label') === 'Duplicate agent {last + 1}'")
    page.keyboard.press("Enter")
    expect(rows).to_have_count(n0 + 2)
    expect(page.locator(f'input[data-field="team.agents[{last + 1}].name"]')).to_be_focused()
    assert page.input_value(f'input[data-field="team.agents[{last + 1}].fire"]') == "4"

    # remove the first agent with Space: focus stays in the table on the next remove button
    page.keyboard.press("Shift+Tab")
    for _ in range(60):
        if page.evaluate("document.activeElement.getAttribute('aria-label') === 'Remove agent 1'"):
            break
        page.keyboard.press("Shift+Tab")
    else:
        raise AssertionError(f"Shift+Tab never reached Remove agent 1, at {focused(page)}")
    page.keyboard.press("Space")
    expect(rows).to_have_count(n0 + 1)
    expect(page.get_by_role("button", name="Remove agent 1")).to_be_focused()

    # job settings typed into the fields reached by Tab: long enough to be cancelled while it runs
    for field, value in (("scenario.horizon", "10"), ("episodes", "20000"), ("evaluation.trials", "20")):
        tab_to(page, f"el => el.dataset && el.dataset.field === '{field}'")
        page.keyboard.press("Control+a")
        page.keyboard.type(value)
    tab_to(page, "el => el.id === 'launch-train'")
    expect(page.locator("#launch-plan")).to_contain_text("20000 episodes")
    page.keyboard.press("Enter")
    page.wait_for_url(re.compile(r"#/jobs\?job=\d+"), timeout=20000)
    job_id = int(re.search(r"job=(\d+)", page.url).group(1))
    cfg = server.get(f"/api/jobs/{job_id}")["request"]["config"]
    assert cfg["episodes"] == 20000 and cfg["scenario"]["horizon"] == 10
    assert len(cfg["team"]["agents"]) == n0 + 1 and cfg["team"]["agents"][-1]["fire"] == 4

    # watch it: its curve grows below the list; then cancel it from the keyboard
    page.wait_for_function("Number((document.querySelector('#job-curve') || {dataset: {}}).dataset.points) > 0",
                           timeout=60000)
    row = page.locator(f'#jobs-table tr[data-job="{job_id}"]')
    expect(row).to_have_attribute("data-status", "running", timeout=30000)
    tab_to(page, f"el => el.getAttribute('aria-label') === 'Cancel job {job_id}'")
    shot(page, "keyboard-cancel-focused")
    page.keyboard.press("Enter")
    expect(row).to_have_attribute("data-status", "cancelled", timeout=30000)
    assert server.get(f"/api/jobs/{job_id}")["status"] == "cancelled"
    # the announcer said so, politely
    expect(page.locator("#announcer")).to_contain_text(f"Job {job_id} cancelled", timeout=10000)


def test_keyboard_only_select_runs_and_compare(page, trained):
    page.goto(f"{page.base}/#/runs")
    page.wait_for_selector("#runs-table tbody tr")
    for rid in trained[:2]:
        tab_to(page, f"el => el.dataset && el.dataset.run === '{rid}' && el.type === 'checkbox'")
        page.keyboard.press("Space")
    expect(page.locator("#compare-selected")).to_have_text("Compare 2 runs")
    page.keyboard.press("Shift+Tab")  # Compare is above the table: back to it
    for _ in range(80):
        if page.evaluate("document.activeElement.id === 'compare-selected'"):
            break
        page.keyboard.press("Shift+Tab")
    page.keyboard.press("Enter")
    page.wait_for_url(re.compile(r"#/compare\?runs="))
    page.wait_for_selector("#curve-system_score .main-svg")
    # a chart's tools are one tab stop: Tab reaches the toolbar's first button, arrows move inside it
    tab_to(page, "el => el.closest && !!el.closest('#curve-system_score .modebar')")
    first = focused(page)
    page.keyboard.press("ArrowRight")
    assert focused(page) != first
    expect(page.locator("#curve-system_score .modebar")).to_have_css("opacity", "1")
    page.keyboard.press("Tab")  # one Tab leaves the toolbar
    assert not page.evaluate("!!document.activeElement.closest('#curve-system_score .modebar')")


def test_job_progress_is_announced_by_status_and_quarter_not_by_tick(page):
    page.goto(f"{page.base}/#/runs")
    page.wait_for_selector("main .view")
    news = page.evaluate("""async () => {
        const { progressNews } = await import('/js/jobs.js');
        const seen = new Map();
        const j = (id, status, progress) => ({ id, status, progress });
        const steps = [
          [j(1, 'running', 0.05), j(2, 'queued', 0)],   // the first look: nothing said
          [j(1, 'running', 0.10), j(2, 'queued', 0)],   // a tick: nothing
          [j(1, 'running', 0.30), j(2, 'running', 0)],  // 1 passes a quarter (watched), 2 starts
          [j(1, 'running', 0.45), j(2, 'running', 0.3)],// 2 passes a quarter but is not watched
          [j(1, 'running', 0.99), j(2, 'running', 0.4)],// 1 jumps to the last quarter: said once
          [j(1, 'succeeded', 1.0), j(2, 'running', 0.5), j(3, 'queued', 0)],  // 1 ends; 3 appears: shown, not said
        ];
        return steps.map((s) => progressNews(s, seen, 1));
    }""")
    assert news == [[], [], ["Job 1: 25% done", "Job 2 running"], [], ["Job 1: 75% done"], ["Job 1 succeeded"]]
