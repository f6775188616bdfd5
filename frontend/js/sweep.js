// Sweep view (#/sweep/<job_id>): a sweep job's results as the server summarised them (core/experiments/sweep.py). One
// varied field: score against the value with 95% CIs across seeds and the baselines and potential as reference
// lines, failure rate and completion step, learning curves per point. Two fields: heatmaps. A CSV link beside
// every chart, and the numbers in a table. #/sweep alone lists the sweep jobs. The browser only draws.
import { api, csvUrl, poll } from "./api.js";
import { band, chartBox, ciErrors, color, heatTraces, plot } from "./charts.js";
import { csvLink } from "./csv.js";
import { card, emptyState, fill, h, statusPill } from "./dom.js";
import { jobResults } from "./jobpage.js";
import { BASELINE_COLORS, FRACTION_HELP, isHeuristic, knowsText, orderedBaselines, PLANNER_FRACTION_HELP, policyName, potentialText }
  from "./evaluation.js";
import { ago, ci, num, pct } from "./format.js";

const TEAM = "#3b6fd8";
const ONLY = "#e15759";

/** "theta[0] over 0.5, 1, 2, 5" for each varied field. */
export function varyText(vary) {
  return (vary || []).map((v) => {
    const who = v.agents === undefined || v.agents === null || v.agents === "all" ? "" : ` of agent ${[].concat(v.agents).join(", ")}`;
    const vals = (v.values || []).map((x) => (x === null ? "off" : String(x))).join(", ");
    return `${v.field}${who} over ${vals}`;
  }).join(" × ");
}

function listView(root) {
  root.append(h("div", { class: "page-head" }, h("div", {}, h("h1", {}, "Sweeps"),
    h("p", {}, "Sweep jobs: one field (or two, a grid) of a team or scenario varied over values, every point trained "
      + "once per seed. Start one from the composer: switch a field to vary in its Sweep card."))));
  const box = h("div", { class: "stack", id: "sweep-list" });
  root.append(card("Sweep jobs", { body: box }));
  return poll(async () => {
    const res = await api.jobs({ kind: "sweep", limit: 100 });
    if (!res.items.length) {
      fill(box, emptyState("No sweeps yet", "Compose a team, vary a field in the Sweep card and launch it.",
        h("a", { class: "btn primary", href: "#/compose" }, "Compose a team")));
      return true;
    }
    fill(box, h("div", { class: "table-wrap" }, h("table", { class: "data", id: "sweep-jobs" },
      h("caption", { class: "sr-only" }, "Sweep jobs, newest first"),
      h("thead", {}, h("tr", {}, ...["Job", "Varies", "Runs", "Status", "Created"].map((t) => h("th", { scope: "col" }, t)))),
      h("tbody", {}, res.items.map((j) => h("tr", {},
        h("th", { scope: "row" }, h("a", { href: `#/sweep/${j.id}` }, `#${j.id}`)),
        h("td", {}, varyText(j.request.vary)), h("td", { class: "num" }, String(j.run_ids.length)),
        h("td", {}, statusPill(j.status)), h("td", { class: "small muted" }, ago(j.created_at))))))));
    return true;
  }, 4000);
}

export function mount(root, { arg }) {
  const id = Number(arg);
  if (!Number.isInteger(id) || id < 1) return listView(root);
  return jobResults(root, {
    id, kind: "sweep", prefix: "sweep", title: (j) => `Sweep #${j}`, load: api.sweep,
    about: (job) => {
      const req = job.request || {};
      return `${req.name || "sweep"}: ${varyText(req.vary)}; ${job.run_ids.length} runs `
        + `(${req.seeds ?? 2} seed${req.seeds === 1 ? "" : "s"} per point)${req.preset ? ` of ${req.preset}` : ""}.`;
    },
    pendingText: "The charts appear here when every run is trained and evaluated; the Jobs view shows live curves.",
    render: (content, s) => render(content, id, s.results),
  });
}

function render(content, id, res) {
  const pts = res.points;
  const axes = res.vary;
  const grid = res.grid;
  const sub = `mean across ${res.seeds} seed${res.seeds === 1 ? "" : "s"} with 95% CI; ${res.episodes} episodes, `
    + `${res.trials} evaluation trials per run`;
  const cards = grid ? gridCards(id, res, sub) : lineCards(id, res, sub);
  fill(content, ...cards, curvesCard(id, res), tableCard(id, res));
  content.dataset.points = String(pts.length);
  content.dataset.axes = String(axes.length);
}

const mean = (s) => (s ? s.mean : null);
const lo = (s) => (s && s.ci95 ? s.ci95[0] : null);
const hi = (s) => (s && s.ci95 ? s.ci95[1] : null);

function chartCard(title, elId, chart, id, csvTitle, sub) {
  const link = csvLink(csvUrl.sweep(id, chart), "CSV", csvTitle);
  const el = chartBox(title, { id: elId, data: link });
  return { el, card: card(title, { id: `${elId}-card`, sub, actions: link, body: h("div", { class: "card-b" }, el) }) };
}

function lineCards(id, res, sub) {
  const pts = res.points;
  const ax = res.vary[0];
  const x = ax.labels;
  const xaxis = { type: "category", title: { text: ax.label } };
  const score = chartCard(`Score by ${ax.label}`, "sweep-score", "score", id, "Download the scores, baselines and potential as CSV", sub);
  const traces = [{ type: "scatter", mode: "lines+markers", name: "team", x, y: pts.map((p) => mean(p.score)),
    line: { color: TEAM, width: 2 }, marker: { size: 8, color: TEAM },
    error_y: ciErrors(pts.map((p) => mean(p.score)), pts.map((p) => lo(p.score)), pts.map((p) => hi(p.score)), TEAM),
    hovertemplate: `${ax.label} %{x}<br>score %{y:.3f}<extra>team</extra>` }];
  if (pts.some((p) => p.completion_score)) {
    const m = pts.map((p) => mean(p.completion_score));
    traces.push({ type: "scatter", mode: "lines+markers", name: "team, completion-only", x, y: m,
      line: { color: ONLY, width: 1.5, dash: "dash" }, marker: { size: 6, color: ONLY },
      error_y: ciErrors(m, pts.map((p) => lo(p.completion_score)), pts.map((p) => hi(p.completion_score)), ONLY),
      hovertemplate: `${ax.label} %{x}<br>completion-only %{y:.3f}<extra></extra>` });
  }
  // the optimum (the potential, knows the state) solid, the planner (from its own belief) dashed, the others dotted
  const legend = { optimum: " (potential)", planner: " (own belief)" };
  for (const [k] of orderedBaselines(pts[0].baselines)) {
    traces.push({ type: "scatter", mode: "lines", name: policyName(k, pts[0].potential, pts[0].planner) + (legend[k] || ""), x,
      y: pts.map((p) => (p.baselines && p.baselines[k] ? p.baselines[k].mean : null)),
      line: { color: BASELINE_COLORS[k] || "#9aa5b4", width: 1.5, dash: k === "optimum" ? "solid" : k === "planner" ? "dash" : "dot" },
      hovertemplate: `${k}${knowsText(k) ? ` (${knowsText(k)})` : ""} %{y:.3f}<extra></extra>` });
  }
  const failure = chartCard(`Failure rate by ${ax.label}`, "sweep-failure", "failure", id, "Download the failure rates as CSV", sub);
  const fm = pts.map((p) => mean(p.failure_rate));
  const completion = chartCard(`First completion step by ${ax.label}`, "sweep-completion", "completion", id,
    "Download the completion steps as CSV", `${sub}; over the trials that completed`);
  const cm = pts.map((p) => mean(p.completion_step));
  setTimeout(() => {
    plot(score.el, traces, { xaxis, yaxis: { title: { text: "discounted system score" } }, uirevision: "sweep-score" });
    plot(failure.el, [{ type: "scatter", mode: "lines+markers", x, y: fm, line: { color: color(2), width: 2 }, marker: { size: 8, color: color(2) },
      error_y: ciErrors(fm, pts.map((p) => lo(p.failure_rate)), pts.map((p) => hi(p.failure_rate)), color(2)),
      hovertemplate: `${ax.label} %{x}<br>failure %{y:.1%}<extra></extra>` }],
    { xaxis, yaxis: { title: { text: "failure rate" }, tickformat: ".0%", range: [0, 1.05] }, margin: { t: 16 }, uirevision: "sweep-failure" });
    plot(completion.el, [{ type: "scatter", mode: "lines+markers", x, y: cm, line: { color: color(3), width: 2 }, marker: { size: 8, color: color(3) },
      error_y: ciErrors(cm, pts.map((p) => lo(p.completion_step)), pts.map((p) => hi(p.completion_step)), color(3)),
      hovertemplate: `${ax.label} %{x}<br>step %{y:.1f}<extra></extra>` }],
    { xaxis, yaxis: { title: { text: "first completion step" }, rangemode: "tozero" }, margin: { t: 16 },
      annotations: cm.every((v) => v === null) ? [{ text: "no trial completed every task", showarrow: false, xref: "paper", yref: "paper",
        x: 0.5, y: 0.5 }] : [], uirevision: "sweep-completion" });
  });
  return [score.card, h("div", { class: "grid two" }, failure.card, completion.card)];
}

function heat(el, z, g, fmt, { zmin, zmax } = {}) {
  const flat = z.flat().filter((v) => v !== null && Number.isFinite(v));
  const a = zmin ?? (flat.length ? Math.min(...flat) : 0);
  const b = zmax ?? (flat.length ? Math.max(...flat) : 1);
  plot(el, heatTraces(z, g.x, g.y, { zmin: a, zmax: b === a ? a + 1 : b, hover: `${g.x_label} %{x}, ${g.y_label} %{y}: %{z:${fmt}}` }), {
    xaxis: { type: "category", title: { text: g.x_label } }, yaxis: { type: "category", title: { text: g.y_label } },
    margin: { t: 16 }, uirevision: el.id });
}

function gridCards(id, res, sub) {
  const g = res.grid;
  const score = chartCard(`Score by ${g.x_label} and ${g.y_label}`, "sweep-score", "score", id,
    "Download the scores, baselines and potential as CSV", `${sub}; colours from the random baseline to the optimum; the CIs are in the table below`);
  const failure = chartCard("Failure rate", "sweep-failure", "failure", id, "Download the failure rates as CSV", "mean across seeds");
  const completion = chartCard("First completion step", "sweep-completion", "completion", id, "Download the completion steps as CSV",
    "mean across seeds, over the trials that completed");
  const frac = chartCard("Share of the potential", "sweep-fraction", "score", id, "Download the scores and potential fractions as CSV",
    FRACTION_HELP);
  // the share of the way from random to the planner (sweeps from before the planner have none)
  const withPlanner = (g.z.planner_fraction || []).flat().some(Number.isFinite);
  const pfrac = withPlanner ? chartCard("Share of the planner", "sweep-planner-fraction", "score", id,
    "Download the scores and planner fractions as CSV", PLANNER_FRACTION_HELP) : null;
  // the score's colours span random to the optimum (the baselines' means over the points), so a colour says
  // where a point sits between them, not how far from its neighbours; the share of the potential spans 0..1
  const bases = (k) => res.points.map((p) => (p.baselines && p.baselines[k] ? p.baselines[k].mean : null)).filter(Number.isFinite);
  const flat = (z) => z.flat().filter(Number.isFinite);
  const span = (z, a, b) => ({ zmin: Math.min(a, ...flat(z)), zmax: Math.max(b, ...flat(z)) });
  const rand = bases("random");
  const opt = bases("optimum");
  setTimeout(() => {
    heat(score.el, g.z.score, g, ".3f", rand.length && opt.length ? span(g.z.score, Math.min(...rand), Math.max(...opt)) : {});
    heat(failure.el, g.z.failure_rate, g, ".1%", { zmin: 0, zmax: 1 });
    heat(completion.el, g.z.completion_step, g, ".1f");
    heat(frac.el, g.z.potential_fraction, g, ".1%", span(g.z.potential_fraction, 0, 1));
    if (pfrac) heat(pfrac.el, g.z.planner_fraction, g, ".1%", span(g.z.planner_fraction, 0, 1));
  });
  // two cards a row, in this order
  const cards = [score.card, frac.card, ...(pfrac ? [pfrac.card] : []), failure.card, completion.card];
  return cards.filter((_, i) => i % 2 === 0).map((c, i) => h("div", { class: "grid two" }, c, cards[2 * i + 1] || null));
}

function curvesCard(id, res) {
  const pts = res.points;
  const c = chartCard("Learning curves", "sweep-curves", "curves", id, "Download the learning curve bands as CSV",
    "system score, trailing mean of 20 episodes; mean ± std across seeds, per point");
  const opacity = pts.length > 4 ? 0.07 : 0.14;
  setTimeout(() => {
    const tr = [];
    pts.forEach((p, i) => {
      const cv = p.curve.system_score;
      tr.push(...band(cv.episode, cv.mean, cv.std, color(i), { legendgroup: p.label, opacity }));
      tr.push({ x: cv.episode, y: cv.mean, mode: "lines", name: p.label, legendgroup: p.label, line: { color: color(i), width: 2 },
        hovertemplate: `%{y:.3f}<extra>${p.label}</extra>` });
    });
    plot(c.el, tr, { xaxis: { title: { text: "episode" } }, yaxis: { title: { text: "system score" } }, hovermode: "x unified",
      uirevision: "sweep-curves" });
  });
  return c.card;
}

function tableCard(id, res) {
  const pts = res.points;
  const only = pts.some((p) => p.completion_score);
  // a point's planner_fraction is the across-seed summary {mean, ci95}; sweeps from before the planner have none
  const planner = pts.some((p) => (p.planner_fraction && Number.isFinite(p.planner_fraction.mean)) || (p.baselines && p.baselines.planner));
  const plannerName = pts.some((p) => isHeuristic(p.planner)) ? "Planner, heuristic" : "Planner";
  const cols = ["Point", "Score", ...(only ? ["Completion-only"] : []), "Failure rate", "Completion step", "Of potential",
    ...(planner ? ["Of planner"] : []), "Optimum", ...(planner ? [plannerName] : []), "Random", "Potential", "Runs"];
  const titles = { "Of potential": FRACTION_HELP, "Of planner": PLANNER_FRACTION_HELP, Optimum: `the potential: ${knowsText("optimum")}`,
    [plannerName]: `the planner: ${knowsText("planner")}` };
  const ids = Object.fromEntries((res.runs || []).map((r) => [r.label, r.run_id]));
  const runsLink = (p) => {
    const rs = p.runs.map((lab) => ids[lab]).filter(Boolean);
    return rs.length ? h("a", { href: `#/compare?runs=${rs.join(",")}`, "aria-label": `compare ${rs.length} seeds of ${p.label}` },
      `compare ${rs.length} seeds`) : "—";
  };
  const stat = (s, d = 3) => (s && s.mean !== null && s.mean !== undefined ? [num(s.mean, d),
    s.ci95 ? h("div", { class: "small muted" }, ci(s.ci95, d)) : null] : "—");
  const rate = (s) => (s && s.mean !== null ? [pct(s.mean, 1), s.ci95 ? h("div", { class: "small muted" },
    `[${pct(s.ci95[0], 1)}, ${pct(s.ci95[1], 1)}]`) : null] : "—");
  const base = (p, k) => (p.baselines && p.baselines[k] ? num(p.baselines[k].mean, 3) : "—");
  return card("Every point", { id: "sweep-table-card", sub: "mean across seeds with its 95% CI below",
    actions: csvLink(csvUrl.sweep(id, "points"), "CSV", "Download every point's numbers as CSV"),
    body: h("div", { class: "table-wrap" }, h("table", { class: "data", id: "sweep-table" },
      h("caption", { class: "sr-only" }, "Every point of the sweep with its statistics"),
      h("thead", {}, h("tr", {}, ...cols.map((t, i) => h("th", { scope: "col", class: i ? "num" : "", title: titles[t] }, t)))),
      h("tbody", {}, pts.map((p) => h("tr", { dataset: { point: p.label } },
        h("th", { scope: "row" }, p.label),
        h("td", { class: "num" }, stat(p.score)),
        only ? h("td", { class: "num" }, stat(p.completion_score)) : null,
        h("td", { class: "num" }, rate(p.failure_rate)),
        h("td", { class: "num" }, stat(p.completion_step, 1)),
        h("td", { class: "num", title: FRACTION_HELP, dataset: { col: "potential" } }, rate(p.potential_fraction)),
        planner ? h("td", { class: "num", title: PLANNER_FRACTION_HELP, dataset: { col: "of-planner" } }, rate(p.planner_fraction)) : null,
        h("td", { class: "num", dataset: { col: "optimum" } }, base(p, "optimum")),
        planner ? h("td", { class: "num", dataset: { col: "planner" } }, base(p, "planner")) : null,
        h("td", { class: "num" }, base(p, "random")),
        h("td", { class: "small muted" }, potentialText(p.potential, { prefix: false }) || "—"),
        h("td", { class: "small" }, runsLink(p))))))),
  });
}
