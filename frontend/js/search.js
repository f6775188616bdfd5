// Search view. #/search composes a design search over team compositions (team size, each attribute varied over a
// range or fixed, a budget: a mean per attribute or a cost per level with a total; top K, seeds, episodes), shows how
// many compositions are admissible before launch (POST /api/searches/preview: the server counts) and lists the
// search jobs. #/search/<job_id> shows a search's results (core/experiments/search.py): every composition ranked by potential,
// beside its planner score and planner rank (no training either), the learned score of those trained, the scatter of
// learned score vs potential with Spearman's rho of the learned score against each ranking, the Pareto
// front of score vs failure rate and cost, a CSV beside each, and "Open in composer" on every row. The browser
// only draws; the server computes every number.
import { api, csvUrl } from "./api.js";
import { chartBox, ciErrors, plot } from "./charts.js";
import { loadConfig } from "./composer.js";
import { csvLink } from "./csv.js";
import { card, emptyState, fill, h, nextId, statusPill, toast } from "./dom.js";
import { HEURISTIC, isHeuristic, knowsText, PLANNER_HELP, POTENTIAL_HELP } from "./evaluation.js";
import { jobResults } from "./jobpage.js";
import { ago, ci, num, pct } from "./format.js";

const ATTRS = ["fire", "rescue", "sensing", "comm"];
const LABEL = { fire: "Fire", rescue: "Rescue", sensing: "Sensing", comm: "Comm" };
const KEY = "htlab.search.v1";
const TOP = "#3b6fd8";
const RANDOM = "#c4581b";
const FRONT = "#2a9d6f";
const NUMBERS = ["team_size", "top", "random", "seeds", "episodes", "trials", "horizon"];

function defaults() {
  const attr = (mode, lo, hi, value, mean) => ({ mode, lo, hi, value, mean, cost: ["0", "1", "2", "3", "4", "5"] });
  return { team_size: "3", top: "4", random: "2", seeds: "3", episodes: "3000", trials: "1000", horizon: "",
    preset: "disaster-relief", objective: "score", budget: "mean", total: "12",
    attrs: { fire: attr("vary", "0", "5", "2", "2"), rescue: attr("vary", "0", "5", "2", "2"),
      sensing: attr("fixed", "0", "5", "2", ""), comm: attr("fixed", "0", "5", "2", "") } };
}

function loadState() {
  try {
    const s = JSON.parse(localStorage.getItem(KEY) || "null");
    return s && s.attrs && ATTRS.every((a) => s.attrs[a]) ? { ...defaults(), ...s } : defaults();
  } catch {
    return defaults();
  }
}

/** The request body the form says (empty fields left out: the server's defaults). */
export function bodyOf(s) {
  const n = (v) => (v === "" || v === null || v === undefined ? undefined : Number(v));
  const body = { team_size: n(s.team_size), ranges: {}, fixed: {}, budget: {} };
  for (const a of ATTRS) {
    const x = s.attrs[a];
    if (x.mode === "vary") body.ranges[a] = [n(x.lo), n(x.hi)];
    else body.fixed[a] = n(x.value);
  }
  const varied = ATTRS.filter((a) => s.attrs[a].mode === "vary");
  if (s.budget === "mean") {
    body.budget.mean = Object.fromEntries(varied.filter((a) => s.attrs[a].mean !== "").map((a) => [a, n(s.attrs[a].mean)]));
  } else {
    body.budget.cost = Object.fromEntries(varied.map((a) => [a, s.attrs[a].cost.map(n)]));
    body.budget.total = n(s.total);
  }
  for (const k of NUMBERS.slice(1)) if (n(s[k]) !== undefined) body[k] = n(s[k]);
  if (s.preset) body.preset = s.preset;
  if (s.objective && s.objective !== "score") body.objective = s.objective;
  return body;
}

function numIn(value, attrs) {
  return h("input", { type: "number", inputmode: "numeric", value, ...attrs });
}

function composeView(root) {
  const state = loadState();
  const fields = {};
  const preview = h("div", { id: "search-preview", class: "stack", "aria-live": "polite" });
  const form = h("form", { id: "search-form", class: "stack", novalidate: true });
  const launch = h("button", { type: "submit", class: "btn primary", id: "search-launch" }, "Launch search");
  const budgetNote = h("div", { id: "search-budget-error" });
  let timer = null;
  let seq = 0;

  const save = () => {
    try { localStorage.setItem(KEY, JSON.stringify(state)); } catch { /* storage disabled */ }
  };
  const reg = (name, input) => {
    input.dataset.field = name;
    fields[name] = input;
    return input;
  };
  const labelled = (text, input, hint) => {
    input.id = input.id || nextId("se");
    return h("div", { class: "field" }, h("label", { for: input.id }, text), input, hint ? h("span", { class: "hint" }, hint) : null);
  };
  const bind = (obj, key, input, redraw = false) => {
    input.addEventListener(input.tagName === "SELECT" || input.type === "radio" ? "change" : "input", () => {
      obj[key] = input.type === "radio" ? input.value : input.value;
      save();
      if (redraw) draw();
      else schedule();
    });
    return input;
  };

  function clearErrors() {
    for (const el of form.querySelectorAll(".field-error")) el.remove();
    for (const el of form.querySelectorAll("[aria-invalid]")) {
      el.removeAttribute("aria-invalid");
      el.removeAttribute("aria-describedby");
      el.classList.remove("invalid");
    }
    fill(budgetNote);
  }

  function showError(e) {
    const field = e.field || "";
    const el = fields[field] || fields[field.replace(/\[\d+\]$/, "[0]")] || fields[`${field}[0]`];
    const msg = h("div", { class: "field-error", id: nextId("err"), role: "alert" }, e.detail || e.message);
    if (el) {
      el.classList.add("invalid");
      el.setAttribute("aria-invalid", "true");
      el.setAttribute("aria-describedby", msg.id);
      (el.closest(".field") || el.parentElement).append(msg);
    } else {
      budgetNote.append(h("p", { class: "notice err", role: "alert", id: msg.id }, e.detail || e.message));
    }
  }

  function schedule() {
    clearTimeout(timer);
    timer = setTimeout(runPreview, 300);
  }

  async function runPreview() {
    const mine = ++seq;
    fill(preview, h("p", { class: "muted small" }, "Counting the admissible compositions…"));
    try {
      const p = await api.searchPreview(bodyOf(state));
      if (mine !== seq) return;
      clearErrors();
      launch.disabled = false;
      paintPreview(p);
    } catch (e) {
      if (mine !== seq) return;
      clearErrors();
      launch.disabled = true;
      showError(e);
      fill(preview, h("p", { class: "notice err", id: "search-preview-error" }, `Not a valid search: ${e.detail || e.message}`));
    }
  }

  function paintPreview(p) {
    const count = p.admissible === null ? `more than ${p.admissible_more_than.toLocaleString()}` : p.admissible.toLocaleString();
    const rungs = p.rungs.map((r) => `rung ${r.rung + 1}: up to ${r.candidates} × ${r.seeds} seed${r.seeds === 1 ? "" : "s"} × `
      + `${r.episodes.toLocaleString()} episodes`).join("; ");
    fill(preview,
      h("p", { class: "big-number" }, h("strong", { id: "search-admissible" }, count),
        ` admissible composition${p.admissible === 1 ? "" : "s"}`),
      h("p", { class: "small" }, p.mode === "enumerated"
        ? `Stage one ranks every one by its ${p.potential} potential (agents that are permutations of each other counted once; `
          + `${p.free.toLocaleString()} compositions of the ranges before the budget).`
        : `Too many to rank every one: stage one samples ${p.ranked} of them with Optuna, each by its ${p.potential} potential.`),
      h("p", { class: "small" }, `Stage two trains ${p.candidates} (top ${state.top || 4} and ${state.random || 2} random) with `
        + `successive halving — ${rungs}; at most ${p.episodes_most.toLocaleString()} episodes in all.`));
  }

  function attrRow(a) {
    const x = state.attrs[a];
    const mode = bind(x, "mode", h("select", { "aria-label": `${LABEL[a]}: vary or fixed` },
      h("option", { value: "vary", selected: x.mode === "vary" }, "vary"),
      h("option", { value: "fixed", selected: x.mode === "fixed" }, "fixed")), true);
    const cells = [h("th", { scope: "row" }, LABEL[a]), h("td", {}, mode)];
    if (x.mode === "vary") {
      cells.push(h("td", {}, h("div", { class: "row" },
        reg(`ranges.${a}[0]`, bind(x, "lo", numIn(x.lo, { min: 0, max: 5, "aria-label": `${LABEL[a]} from`, class: "narrow" }))),
        h("span", { "aria-hidden": "true" }, "to"),
        reg(`ranges.${a}[1]`, bind(x, "hi", numIn(x.hi, { min: 0, max: 5, "aria-label": `${LABEL[a]} to`, class: "narrow" }))))));
      if (state.budget === "mean") {
        cells.push(h("td", {}, reg(`budget.mean.${a}`, bind(x, "mean", numIn(x.mean, { min: 0, max: 5, step: "any",
          "aria-label": `${LABEL[a]}: team mean (blank: any)`, class: "narrow" })))));
      } else {
        cells.push(h("td", {}, h("div", { class: "row cost-row" }, x.cost.map((c, i) => reg(`budget.cost.${a}[${i}]`,
          bind(x.cost, i, numIn(c, { min: 0, step: "any", "aria-label": `${LABEL[a]}: cost of level ${i}`, class: "narrow" })))))));
      }
    } else {
      cells.push(h("td", {}, reg(`fixed.${a}`, bind(x, "value", numIn(x.value, { min: 0, max: 5, "aria-label": `${LABEL[a]}: level of every agent`, class: "narrow" })))),
        h("td", { class: "muted small" }, "—"));
    }
    return h("tr", { dataset: { attr: a } }, ...cells);
  }

  function draw() {
    const budgetHead = state.budget === "mean" ? "Team mean" : "Cost of level 0, 1, …, 5";
    const radios = ["mean", "cost"].map((b) => h("label", { class: "row" },
      bind(state, "budget", h("input", { type: "radio", name: "search-budget", value: b, checked: state.budget === b }), true),
      b === "mean" ? "a mean per attribute" : "a cost per level and a total"));
    const presets = h("select", {}, ["disaster-relief", "disaster-relief-aux", "firefighting-classic"].map((p) =>
      h("option", { value: p, selected: state.preset === p }, p)));
    fill(form,
      h("div", { class: "grid three" },
        labelled("Team size", reg("team_size", bind(state, "team_size", numIn(state.team_size, { min: 1, max: 16 }))), "agents per team"),
        labelled("Scenario", reg("preset", bind(state, "preset", presets)), "its houses, levels and horizon"),
        labelled("Horizon", reg("horizon", bind(state, "horizon", numIn(state.horizon, { min: 1, max: 500, placeholder: "the scenario's" }))),
          "steps per episode; blank: the scenario's")),
      h("fieldset", { class: "search-budget" }, h("legend", {}, "Budget"), h("div", { class: "row" }, radios),
        state.budget === "cost" ? labelled("Total", reg("budget.total", bind(state, "total", numIn(state.total, { min: 0, step: "any" }))),
          "the most a team may cost") : null, budgetNote),
      h("div", { class: "table-wrap" }, h("table", { class: "data", id: "search-attrs" },
        h("caption", { class: "sr-only" }, "Each attribute: varied over a range or fixed, and its budget"),
        h("thead", {}, h("tr", {}, ...["Attribute", "Mode", "Range or level", budgetHead].map((t) => h("th", { scope: "col" }, t)))),
        h("tbody", {}, ATTRS.map(attrRow)))),
      h("div", { class: "grid three" },
        ...[["top", "Top K", "the best by potential trained"], ["random", "Random others", "trained as a check of the potential"],
          ["seeds", "Seeds", "of the last rung"], ["episodes", "Episodes", "per run of the last rung"],
          ["trials", "Evaluation trials", "per run"]].map(([k, t, hint]) =>
          labelled(t, reg(k, bind(state, k, numIn(state[k], { min: k === "random" ? 0 : 1 }))), hint)),
        labelled("Objective", reg("objective", bind(state, "objective", h("select", {},
          h("option", { value: "score", selected: state.objective !== "score_cost" }, "score"),
          h("option", { value: "score_cost", selected: state.objective === "score_cost" }, "score and cost")))),
        "score and cost: the top K from the potential-vs-cost front")),
      h("div", { class: "row" }, launch));
    schedule();
  }

  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    launch.disabled = true;
    try {
      const job = await api.submit({ kind: "search", ...bodyOf(state) });
      toast(`Search #${job.id} queued`);
      location.hash = `#/search/${job.id}`;
    } catch (e) {
      clearErrors();
      showError(e);
      launch.disabled = false;
    }
  });

  root.append(h("div", { class: "page-head" }, h("div", {}, h("h1", {}, "Design search"),
    h("p", {}, "Which composition is best under a capability budget? Stage one ranks every admissible team by its "
      + "potential (the exact centralised optimum); stage two trains the top ones and a few random others as a check."))),
  h("div", { class: "grid side" }, card("Search space", { id: "search-space", body: h("div", { class: "card-b" }, form) }),
    card("Before launch", { id: "search-before", body: h("div", { class: "card-b" }, preview) })),
  jobsCard());
  draw();
  return () => clearTimeout(timer);
}

function jobsCard() {
  const box = h("div", { class: "card-b", id: "search-jobs" });
  api.jobs({ kind: "search", limit: 50 }).then((res) => {
    if (!res.items.length) return fill(box, emptyState("No searches yet", "Compose one above and launch it."));
    return fill(box, h("div", { class: "table-wrap" }, h("table", { class: "data" },
      h("caption", { class: "sr-only" }, "Search jobs, newest first"),
      h("thead", {}, h("tr", {}, ...["Job", "Team size", "Status", "Created"].map((t) => h("th", { scope: "col" }, t)))),
      h("tbody", {}, res.items.map((j) => h("tr", {},
        h("th", { scope: "row" }, h("a", { href: `#/search/${j.id}` }, `Search #${j.id}`)),
        h("td", {}, String(j.request.team_size)), h("td", {}, statusPill(j.status)), h("td", { class: "small muted" }, ago(j.created_at))))))));
  }).catch((e) => fill(box, h("p", { class: "notice err" }, e.message)));
  return card("Searches", { id: "search-jobs-card", body: box });
}

export function mount(root, { arg }) {
  const id = Number(arg);
  if (!Number.isInteger(id) || id < 1) return composeView(root);
  return jobResults(root, {
    id, kind: "search", prefix: "search", title: (j) => `Design search #${j}`, load: api.search,
    about: (job) => `Compositions of ${job.request.team_size} agents; top ${job.request.top ?? 4} and `
      + `${job.request.random ?? 2} random trained.`,
    phaseText: (p) => (p === "potential" ? "stage one: potentials" : `stage two: ${p}`),
    pendingText: "The ranked table and the charts appear here when the search finishes.",
    render: (content, s) => render(content, id, s.results),
  });
}

const rungText = (res, k) => `rung ${k + 1}: ${res.rungs[k].seeds} seed${res.rungs[k].seeds === 1 ? "" : "s"} × ${res.rungs[k].episodes} episodes`;

function render(content, id, res) {
  const info = res.stage_one;
  const about = info.mode === "enumerated"
    ? `${info.admissible} admissible compositions, every one ranked by its potential (${info.methods.join(", ")}) in ${num(info.seconds, 1)} s`
    : `a sample of ${info.ranked} compositions (of more than ${info.admissible_more_than}), ranked by potential`;
  // the planner's stage one, where the search has it (searches from before the planner have none)
  const planner = info.planner_methods && info.planner_methods.length ? ` Each is also scored by the planner (${PLANNER_HELP}; `
    + `${info.planner_methods.join(", ")}, ${info.planner_trials} trials)${info.spearman_potential_planner === null
      || info.spearman_potential_planner === undefined ? "" : `; the two rankings agree with Spearman's `
      + `${rhoText(info.spearman_potential_planner, info.p_value_potential_planner)}`}.` : "";
  fill(content, h("p", { class: "small", id: "search-summary" }, `${about}.${planner} Stage two: ${res.rungs.map((g, k) =>
    `${rungText(res, k)} (${g.candidates} trained)`).join(", then ")}.`),
  h("div", { class: "grid two" }, scatterCard(id, res), paretoCard(id, res)), tableCard(id, res));
  content.dataset.ranked = String(res.ranked.length);
}

/** "ρ = 0.90 (p < 0.001)" of the server's rho and p, or "ρ n/a (...)" without one. */
function rhoText(rho, p) {
  if (rho === null || rho === undefined) return `ρ ${NO_RHO}`;
  return `ρ = ${rho.toFixed(2)} (p ${p === null || p === undefined ? "n/a" : p < 0.001 ? "< 0.001" : `= ${p.toFixed(3)}`})`;
}

const NO_RHO = "n/a (fewer than 3 points or a constant side)";

function scatterCard(id, res) {
  const sc = res.scatter;
  const link = csvLink(csvUrl.search(id, "scatter"), "CSV", "Download learned score vs potential and planner as CSV");
  const el = chartBox("Learned score against potential or planner score of every trained composition", { id: "search-scatter", data: link });
  // the learned score against each ranking of stage one: the potential's (knows the state) and the planner's
  const withPlanner = sc.points.some((q) => q.planner !== null && q.planner !== undefined);
  const rho = `Spearman's rank correlation of the learned score with the potential: ${rhoText(sc.spearman, sc.p_value)}`
    + (withPlanner ? `; with the planner score: ${rhoText(sc.spearman_planner, sc.p_value_planner)}` : "");
  const axes = { potential: "potential (exact optimum, knows the state)", planner: `planner score (${knowsText("planner")})` };
  const xSel = withPlanner ? h("select", { id: "search-scatter-x", "aria-label": "Horizontal axis of the scatter" },
    h("option", { value: "potential" }, "against the potential"), h("option", { value: "planner" }, "against the planner")) : null;
  const draw = () => {
    const x = xSel ? xSel.value : "potential";
    const traces = ["top", "random"].map((w) => {
      const p = sc.points.filter((q) => q.selected === w);
      const c = w === "top" ? TOP : RANDOM;
      return { type: "scatter", mode: "markers", name: w === "top" ? "top by potential" : "random check", x: p.map((q) => q[x]),
        y: p.map((q) => q.score), text: p.map((q) => `#${q.rank} ${q.label}${withPlanner ? `, planner ${num(q.planner, 3)} (#${q.planner_rank} by planner)` : ""}`), marker: { size: 10, color: c, symbol: w === "top" ? "circle" : "diamond" },
        error_y: ciErrors(p.map((q) => q.score), p.map((q) => (q.score_ci95 ? q.score_ci95[0] : null)), p.map((q) => (q.score_ci95 ? q.score_ci95[1] : null)), c),
        hovertemplate: `%{text}<br>${x} %{x:.3f}<br>learned %{y:.3f}<extra></extra>` };
    });
    el.dataset.x = x;
    plot(el, traces, { xaxis: { title: { text: axes[x] } }, yaxis: { title: { text: `learned score, ${rungText(res, 0)}` } },
      margin: { t: 16 }, uirevision: `search-scatter-${x}` });
  };
  if (xSel) xSel.addEventListener("change", draw);
  setTimeout(draw);
  return card("How learnable each design is", { id: "search-scatter-card",
    sub: `learned score over ${sc.points.length} compositions; ${rungText(res, 0)}, the budget every trained one had`,
    actions: xSel ? [xSel, link] : link, body: h("div", { class: "card-b" }, el, h("p", { class: "small", id: "search-rho" }, `${rho}.`)) });
}

function paretoCard(id, res) {
  const pts = res.scatter.points;
  const link = csvLink(csvUrl.search(id, "pareto"), "CSV", "Download score, failure rate and cost as CSV");
  const el = chartBox("Learned score against failure rate, the Pareto front marked", { id: "search-pareto", data: link });
  setTimeout(() => {
    const on = pts.filter((p) => p.pareto);
    const off = pts.filter((p) => !p.pareto);
    const tr = (p, name, c, sym) => ({ type: "scatter", mode: "markers", name, x: p.map((q) => q.failure_rate), y: p.map((q) => q.score),
      text: p.map((q) => `#${q.rank} ${q.label}, cost ${num(q.cost, 1)}`), marker: { size: p.map((q) => 8 + 2 * Math.sqrt(Math.max(0, q.cost))), color: c, symbol: sym },
      hovertemplate: "%{text}<br>failure %{x:.1%}<br>score %{y:.3f}<extra></extra>" });
    const front = [...on].sort((a, b) => a.failure_rate - b.failure_rate);
    plot(el, [tr(off, "dominated", "#9aa5b4", "circle-open"), tr(on, "Pareto front", FRONT, "star"),
      { type: "scatter", mode: "lines", x: front.map((q) => q.failure_rate), y: front.map((q) => q.score), line: { color: FRONT, dash: "dot" },
        showlegend: false, hoverinfo: "skip" }],
    { xaxis: { title: { text: "failure rate" }, tickformat: ".0%", range: [-0.05, 1.05] }, yaxis: { title: { text: "learned score" } }, margin: { t: 16 }, uirevision: "search-pareto" });
  });
  return card("Pareto front", { id: "search-pareto-card", sub: `score (higher), failure rate and cost (lower; marker size); ${rungText(res, 0)}`,
    actions: link, body: h("div", { class: "card-b" }, el, h("p", { class: "small", id: "search-front" },
      `On the front: ${pts.filter((p) => p.pareto).map((p) => `#${p.rank} ${p.label}`).join(", ") || "—"}.`)) });
}

function openInComposer(res, row) {
  const sp = res.space;
  const d = sp.decision;
  const k = d.theta_agents === null || d.theta_agents === undefined ? row.agents.length : d.theta_agents;
  const agents = row.agents.map((a, i) => ({ ...a, theta: i < k ? d.theta : null, b_th: d.b_th, u: d.u, w: d.w, name: `a${i}` }));
  loadConfig({ team: { name: row.label, agents }, scenario: sp.scenario, episodes: sp.episodes, seed: sp.seed, reward: sp.reward },
    `search-rank${row.rank}`);
  location.hash = "#/compose";
}

function tableCard(id, res) {
  const varied = res.space.ranges ? Object.keys(res.space.ranges) : ["fire", "rescue"];
  const withPlanner = res.ranked.some((r) => r.planner !== null && r.planner !== undefined); // none in old searches
  const cols = ["Rank", `Composition (${varied.join("-")} per agent)`, "Potential", ...(withPlanner ? ["Planner", "Planner rank"] : []),
    "Cost", "Trained", "Rungs", "Learned score", "Failure", ""];
  const numeric = new Set(["Rank", "Potential", "Planner", "Planner rank", "Cost", "Rungs", "Learned score", "Failure"]);
  const titles = { Potential: `the exact centralised optimum: ${POTENTIAL_HELP}`,
    Planner: `each agent alone: ${PLANNER_HELP}; mean over its trials, 95% CI below`,
    "Planner rank": "the composition's rank by planner score (1 = best)" };
  const score = (r) => (r.score === null ? "—" : [num(r.score, 3), r.score_ci95 ? h("div", { class: "small muted" }, ci(r.score_ci95, 3)) : null]);
  const rows = res.ranked.map((r) => h("tr", { dataset: { rank: String(r.rank), trained: r.stage ? "1" : "0" }, class: r.rank === res.best ? "selected" : null },
    h("td", { class: "num" }, String(r.rank)),
    h("th", { scope: "row" }, r.label),
    h("td", { class: "num" }, num(r.potential, 4), r.method !== "exact" ? h("div", { class: "small muted" }, HEURISTIC) : null),
    withPlanner ? [
      h("td", { class: "num", dataset: { col: "planner" } }, num(r.planner, 4),
        isHeuristic({ method: r.planner_method }) ? h("div", { class: "small muted", dataset: { heuristic: "" } }, "heuristic") : null,
        r.planner_ci95 ? h("div", { class: "small muted" }, ci(r.planner_ci95, 3)) : null),
      h("td", { class: "num", dataset: { col: "planner-rank" } }, r.planner_rank === null || r.planner_rank === undefined ? "—" : String(r.planner_rank))] : null,
    h("td", { class: "num" }, num(r.cost, 1)),
    h("td", {}, r.selected || "—"),
    h("td", { class: "num" }, r.stage ? `${r.stage} of ${res.rungs.length}` : "—"),
    h("td", { class: "num" }, score(r)),
    h("td", { class: "num" }, r.failure_rate === null ? "—" : pct(r.failure_rate, 1)),
    h("td", {}, h("button", { type: "button", class: "btn sm ghost", "aria-label": `Open in composer: #${r.rank} ${r.label}`,
      onclick: () => openInComposer(res, r) }, "Open in composer"))));
  return card("Every composition by potential", { id: "search-table-card",
    sub: `${withPlanner ? `planner: ${PLANNER_HELP}, its rank beside it; ` : ""}learned score: mean over seeds at the last rung reached, `
      + "95% CI across seeds below; the best trained row is highlighted",
    actions: csvLink(csvUrl.search(id, "ranked"), "CSV", "Download the ranked table as CSV"),
    body: h("div", { class: "table-wrap" }, h("table", { class: "data", id: "search-table" },
      h("caption", { class: "sr-only" }, "Every admissible composition ranked by potential, with the learned score of those trained"),
      h("thead", {}, h("tr", {}, ...cols.map((t) => h("th", { scope: "col", class: numeric.has(t) ? "num" : "", title: titles[t] }, t)))),
      h("tbody", {}, rows))) });
}
