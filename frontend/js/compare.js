// Compare runs: overlaid learning curves (belief reward and system score) with a smoothing slider and the
// raw curve faint behind; seeds of one configuration grouped as mean ± std bands; overlaid evaluation
// histograms; bars of mean score (95% CI), failure rate and first completion step. The state (runs,
// smoothing, metric, grouping) lives in the URL, so a copied link reopens the same comparison.
import { api, csvUrl, mapLimit, runDetail } from "./api.js";
import { band, chartBox, ciErrors, color, dataOf, plot, rgba } from "./charts.js";
import { csvButton, csvLink } from "./csv.js";
import { card, emptyState, fill, h, icon } from "./dom.js";
import { FRACTION_HELP, fractionText, hasFraction } from "./evaluation.js";
import { ci, num, pct } from "./format.js";
import { histogramTraces } from "./run.js";
import { scenarioText, teamText } from "./runs.js";
import { idList, replaceParams } from "./state/url.js";
import { acrossSeries, meanCI, proportionCI, rolling, rollingStd, stableKey } from "./stats.js";

const METRICS = {
  both: ["system_score", "belief_reward"],
  system: ["system_score"],
  belief: ["belief_reward"],
};
const ACTIVE = new Set(["queued", "running"]);
const METRIC_LABEL = { system_score: "System score", belief_reward: "Belief reward" };

/** Runs with the same config apart from the seed form one group. */
export function groupRuns(runs, details, grouped) {
  const groups = [];
  const byKey = new Map();
  for (const r of runs) {
    const cfg = details.get(r.id) && details.get(r.id).config;
    const key = grouped && cfg ? stableKey({ ...cfg, seed: null }) : `run-${r.id}`;
    let g = byKey.get(key);
    if (!g) {
      g = { key, runs: [], label: "" };
      byKey.set(key, g);
      groups.push(g);
    }
    g.runs.push(r);
  }
  for (const g of groups) {
    const labels = [...new Set(g.runs.map((r) => (r.label || r.preset || "run").replace(/\/s\d+$/, "")))];
    g.label = g.runs.length > 1 ? `${labels[0]} (${g.runs.length} seeds)` : `#${g.runs[0].id} ${g.runs[0].label || ""}`.trim();
  }
  return groups;
}

export function mount(root, { params }) {
  let ids = idList(params.runs).slice(0, 20);
  let smooth = Math.max(1, Math.min(500, Number.parseInt(params.smooth, 10) || 20));
  let metric = METRICS[params.metric] ? params.metric : "both";
  let grouped = params.group !== "0";
  let data = null; // {compare, details, evals}

  const head = h("div", { class: "page-head" },
    h("div", {}, h("h1", {}, "Compare runs"),
      h("p", {}, "Learning curves overlaid: the rolling mean over the raw episodes (faint); seeds of one configuration as "
        + "mean ± std across seeds, a single run with its rolling std. Evaluations side by side. The link reopens this view.")),
    h("div", { class: "actions" }, h("button", { type: "button", class: "btn", id: "copy-link", onclick: async () => {
      try {
        await navigator.clipboard.writeText(location.href);
        copyBtnText("Link copied");
      } catch {
        copyBtnText("Copy the address bar");
      }
    } }, icon("external"), "Copy link")));
  function copyBtnText(t) {
    const b = head.querySelector("#copy-link");
    b.lastChild.textContent = t;
    setTimeout(() => { b.lastChild.textContent = "Copy link"; }, 1800);
  }
  root.append(head);

  // ---- controls -------------------------------------------------------------------------------
  const slider = h("input", { type: "range", min: 1, max: 200, step: 1, value: String(smooth), id: "smooth", "aria-describedby": "smooth-out" });
  const out = h("output", { id: "smooth-out", for: "smooth" }, String(smooth));
  const metricSel = h("select", { id: "metric" }, h("option", { value: "both" }, "belief reward and system score"),
    h("option", { value: "system" }, "system score"), h("option", { value: "belief" }, "belief reward"));
  metricSel.value = metric;
  const groupBox = h("input", { type: "checkbox", id: "group-seeds", checked: grouped });
  const addSel = h("select", { id: "add-run", "aria-label": "Add a run to the comparison" }, h("option", { value: "" }, "Add a run…"));
  const chips = h("div", { class: "legend-chips", id: "compare-chips" });
  const controls = h("div", { class: "card", id: "compare-controls" },
    chips,
    h("div", { class: "controls" },
      h("div", { class: "field" }, h("label", { for: "smooth" }, "Smoothing (rolling mean, episodes)"), h("div", { class: "slider" }, slider, out)),
      h("div", { class: "field" }, h("label", { for: "metric" }, "Curves"), metricSel),
      h("div", { class: "field" }, h("span", { class: "label" }, "Seeds"), h("label", { class: "check", for: "group-seeds" }, groupBox, "group seeds of one configuration")),
      h("div", { class: "field" }, h("label", { for: "add-run" }, "Runs"), addSel)));
  const body = h("div", { class: "stack", id: "compare-body" });
  root.append(h("div", { class: "stack" }, controls, body));

  function saveUrl() {
    replaceParams({ runs: ids, smooth: smooth === 20 ? null : smooth, metric: metric === "both" ? null : metric, group: grouped ? null : "0" });
  }

  slider.addEventListener("input", () => {
    smooth = Number(slider.value);
    out.textContent = String(smooth);
    saveUrl();
    scheduleCurves();
  });
  metricSel.addEventListener("change", () => {
    metric = metricSel.value;
    saveUrl();
    renderAll();
  });
  groupBox.addEventListener("change", () => {
    grouped = groupBox.checked;
    saveUrl();
    renderAll();
  });
  addSel.addEventListener("change", () => {
    const v = Number(addSel.value);
    if (v && !ids.includes(v)) {
      ids = [...ids, v].slice(0, 20);
      saveUrl();
      load();
    }
    addSel.value = "";
  });

  api.runs({ limit: 300 }).then((res) => {
    addSel.append(...res.items.map((r) => h("option", { value: String(r.id) }, `#${r.id} ${r.label} · seed ${r.seed} · ${r.status}`)));
  }).catch(() => {});

  // ---- data -----------------------------------------------------------------------------------
  let loadSeq = 0;
  async function load() {
    const seq = ++loadSeq;
    if (!ids.length) {
      data = null;
      fill(chips, h("span", { class: "small muted" }, "No runs chosen yet."));
      fill(body, card("Nothing to compare yet", { body: emptyState("Choose runs",
        "Tick runs on the Runs page and press Compare, or add runs with the menu above.",
        h("div", { style: { marginTop: "10px" } }, h("a", { class: "btn primary", href: "#/runs" }, "Go to Runs"))) }));
      return;
    }
    fill(body, h("div", { class: "notice" }, "Loading…"));
    try {
      const compare = await api.compare(ids);
      const details = new Map();
      await mapLimit(compare.runs, 6, async (r) => details.set(r.id, await runDetail(r.id)));
      const evals = new Map();
      await mapLimit(compare.runs.filter((r) => r.summary && r.summary.eval_id), 4, async (r) => {
        evals.set(r.id, await api.evaluation(r.id));
      });
      if (seq !== loadSeq) return;
      data = { compare, details, evals };
      slider.max = String(Math.max(20, smooth, Math.min(500, Math.floor(compare.episode.length / 2) || 20)));
      slider.value = String(smooth);
      renderAll();
      scheduleRefresh();
    } catch (e) {
      if (seq !== loadSeq) return;
      fill(body, h("div", { class: "notice err" }, `Could not compare: ${e.message}`));
    }
  }

  // While a compared run still trains, its curve grows here too; the user's zoom stays (uirevision).
  let refreshTimer = null;
  function scheduleRefresh() {
    clearTimeout(refreshTimer);
    if (data && data.compare.runs.some((r) => ACTIVE.has(r.status))) refreshTimer = setTimeout(refresh, 3000);
  }
  async function refresh() {
    const seq = loadSeq;
    try {
      const compare = await api.compare(ids);
      if (seq !== loadSeq || !data) return;
      const evalKey = (c) => c.runs.map((r) => `${r.id}:${r.status}:${r.summary.eval_id ?? ""}`).join(",");
      if (evalKey(compare) !== evalKey(data.compare) && !compare.runs.some((r) => ACTIVE.has(r.status))) {
        load(); // finished and evaluated: redraw everything once
        return;
      }
      data.compare = compare;
      drawCurves();
    } catch (e) {
      console.warn("compare refresh:", e.message);
    }
    scheduleRefresh();
  }

  // ---- rendering ------------------------------------------------------------------------------
  let curveEls = [];
  let groups = [];

  function renderAll() {
    if (!data) return;
    groups = groupRuns(data.compare.runs, data.details, grouped);
    groups.forEach((g, i) => { g.color = color(i); });
    fill(chips, h("span", { class: "small muted" }, `${data.compare.runs.length} run${data.compare.runs.length > 1 ? "s" : ""}:`),
      ...data.compare.runs.map((r) => {
        const g = groups.find((x) => x.runs.includes(r));
        return h("span", { class: "chip", title: `${teamText(data.details.get(r.id).config)} — ${scenarioText(data.details.get(r.id).config)}` },
          h("span", { class: "swatch", style: { background: g.color } }),
          h("a", { href: `#/run/${r.id}` }, `#${r.id} ${r.label}`), h("span", { class: "faint small" }, `s${r.seed}`),
          h("button", { type: "button", "aria-label": `Remove run ${r.id} from the comparison`, onclick: () => {
            ids = ids.filter((x) => x !== r.id);
            saveUrl();
            load();
          } }, icon("x")));
      }));

    const metrics = METRICS[metric];
    const curveCsvs = metrics.map(() => csvLink(csvUrl.compare(ids, smooth), "CSV", "Download the aligned curves as CSV"));
    curveEls = metrics.map((m, i) => chartBox(`${METRIC_LABEL[m]} learning curves`, { id: `curve-${m}`, cls: "tall", data: curveCsvs[i] }));
    const curveCards = metrics.map((m, i) => card(`${METRIC_LABEL[m]} during training`, {
      id: `card-${m}`, sub: `${m === "belief_reward" ? "from the agents' beliefs" : "from the true state"} · band ± std`,
      actions: curveCsvs[i],
      body: h("div", { class: "card-b" }, curveEls[i]),
    }));
    const evalRuns = data.compare.runs.filter((r) => data.evals.has(r.id));
    const histCsvBtn = csvButton(() => histCsv(), "CSV", "Download every evaluation trial shown as CSV");
    const histEl = chartBox("Evaluation score histograms", { id: "compare-hist", data: histCsvBtn });
    const barEls = [["score", "Mean score"], ["failure", "Failure rate"], ["completion", "First completion step"]].map(([k, t]) =>
      chartBox(`${t} by configuration, with 95% CI`, { id: `bars-${k}` }));
    const stats = groups.map(groupStats);
    const summaryCols = ["group", "runs", "seeds", "trials", "mean_score", "ci95_low", "ci95_high", "failure_rate",
      "failure_ci95_low", "failure_ci95_high", "completion_step_mean", "completion_ci95_low", "completion_ci95_high", "training_score_last20"];
    const summaryRows = stats.map((s) => ({
      group: s.label, runs: s.runs.map((r) => r.id).join(" "), seeds: s.runs.map((r) => r.seed).join(" "), trials: s.trials,
      mean_score: s.score.mean, ci95_low: s.score.lo, ci95_high: s.score.hi, failure_rate: s.failure.p,
      failure_ci95_low: s.failure.lo, failure_ci95_high: s.failure.hi, completion_step_mean: s.completion.mean,
      completion_ci95_low: s.completion.lo, completion_ci95_high: s.completion.hi, training_score_last20: s.last20,
      potential_fraction: s.potential ? s.potential.potential_fraction : null, optimum_mean: s.optimum ? s.optimum.mean : null,
    }));
    const summaryCsv = () => ({ name: `htlab-compare-${ids.join("-")}-summary.csv`, rows: summaryRows,
      columns: hasFraction(stats.map((s) => s.potential)) ? [...summaryCols, "potential_fraction", "optimum_mean"] : summaryCols });
    const withFraction = hasFraction(stats.map((s) => s.potential));
    const heads = ["Configuration", "Runs", "Trials", "Mean score", "95% CI", ...(withFraction ? ["Of potential", "Optimum"] : []),
      "Failure", "First completion", "Training (last 20)"];
    const table = h("table", { class: "data", id: "compare-summary" },
      h("caption", { class: "sr-only" }, "Summary of each configuration"),
      h("thead", {}, h("tr", {}, h("th", { scope: "col", class: "c" }, h("span", { class: "sr-only" }, "Colour")),
        ...heads.map((t, i) => h("th", { scope: "col", class: i >= 2 ? "num" : "", title: t === "Of potential" ? FRACTION_HELP : null }, t)))),
      h("tbody", {}, stats.map((s) => h("tr", {},
        h("td", { class: "c" }, h("span", { class: "chip swatch", style: { display: "inline-block", width: "10px", height: "10px", padding: 0, border: 0, borderRadius: "3px", background: s.color } })),
        h("th", { scope: "row" }, s.label, h("div", { class: "small faint" }, teamText(data.details.get(s.runs[0].id).config))),
        h("td", { class: "small" }, s.runs.map((r) => `#${r.id}`).join(" ")),
        h("td", { class: "num" }, s.trials ? String(s.trials) : "—"),
        h("td", { class: "num" }, num(s.score.mean, 3)), h("td", { class: "num small muted" }, s.score.mean === null ? "" : ci([s.score.lo, s.score.hi])),
        withFraction ? [h("td", { class: "num", dataset: { col: "potential" } }, fractionText(s.potential)),
          h("td", { class: "num", dataset: { col: "optimum" } }, s.optimum ? num(s.optimum.mean, 3) : "—")] : null,
        h("td", { class: "num" }, pct(s.failure.p, 1)), h("td", { class: "num" }, num(s.completion.mean, 1)),
        h("td", { class: "num" }, num(s.last20, 2))))));
    const barsCsv = csvButton(summaryCsv, "CSV", "Download the bar values as CSV");
    for (const el of barEls) dataOf(el, barsCsv);

    fill(body, 
      h("div", { class: metrics.length > 1 ? "grid two" : "stack" }, curveCards),
      evalRuns.length ? h("div", { class: "grid two" },
        card("Evaluation scores", { id: "card-hist", sub: grouped ? "trials pooled over seeds" : "per run",
          actions: histCsvBtn,
          body: h("div", { class: "card-b" }, histEl) }),
        card("Results with 95% CI", { id: "card-bars", sub: "mean score · failure rate · first completion step",
          actions: barsCsv,
          body: h("div", { class: "card-b grid three", style: { gap: "6px" } }, barEls) }))
        : card("Evaluation", { body: emptyState("None of these runs is evaluated yet", "Open a run and evaluate it, or train with “Evaluate after training”.") }),
      card("Summary", { id: "card-summary", actions: csvButton(summaryCsv, "CSV", "Download the summary table as CSV"),
        body: h("div", { class: "table-wrap" }, table) }));

    drawCurves();
    if (evalRuns.length) {
      drawHist(histEl);
      drawBars(barEls, stats.filter((s) => s.trials));
    }
  }

  function groupStats(g) {
    const evs = g.runs.map((r) => data.evals.get(r.id)).filter(Boolean);
    const trials = evs.flatMap((e) => e.trials);
    const last20 = g.runs.map((r) => r.summary.score_last20).filter((x) => x !== undefined && x !== null);
    const base = { ...g, trials: trials.length, last20: last20.length ? last20.reduce((a, b) => a + b, 0) / last20.length : null };
    if (evs.length === 1) {
      const s = evs[0].summary.team;
      const optimum = evs[0].summary.baselines ? evs[0].summary.baselines.optimum || null : null;
      return { ...base, potential: s, optimum,
        score: { mean: s.mean, lo: s.ci95[0], hi: s.ci95[1] },
        failure: { p: s.failure_rate, lo: s.failure_ci95[0], hi: s.failure_ci95[1] },
        completion: { mean: s.completion_step_mean ?? null, lo: s.completion_step_ci95 ? s.completion_step_ci95[0] : null,
          hi: s.completion_step_ci95 ? s.completion_step_ci95[1] : null } };
    }
    const sc = meanCI(trials.map((t) => t.score));
    const f = proportionCI(trials.filter((t) => t.failed).length, trials.length);
    const cs = meanCI(trials.filter((t) => t.completion_step !== null).map((t) => t.completion_step));
    return { ...base, score: sc, failure: f, completion: cs };
  }

  function histCsv() {
    const rows = [];
    for (const g of groups) {
      for (const r of g.runs) {
        const ev = data.evals.get(r.id);
        if (!ev) continue;
        for (const t of ev.trials) rows.push({ group: g.label, run_id: r.id, seed: r.seed, eval_id: ev.eval_id, ...t });
      }
    }
    return { name: `htlab-compare-${ids.join("-")}-trials.csv`, columns: ["group", "run_id", "seed", "eval_id", "trial", "score", "completion_step", "failed"], rows };
  }

  let pending = false;
  function scheduleCurves() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => {
      pending = false;
      drawCurves();
      for (const c of body.querySelectorAll(".card-h a.csv")) c.href = csvUrl.compare(ids, smooth);
    });
  }

  function drawCurves() {
    if (!data) return;
    const x = data.compare.episode;
    METRICS[metric].forEach((m, idx) => {
      const el = curveEls[idx];
      const traces = [];
      for (const g of groups) {
        const series = g.runs.map((r) => data.compare.series.find((s) => s.run_id === r.id)[m]);
        const name = g.label;
        if (series.length === 1) {
          // one run: the band is the rolling std over the smoothing window (the paper's Fig. 4 / 7 shading)
          const sm = rolling(series[0], smooth);
          traces.push({ x, y: series[0], mode: "lines", name: `${name} raw`, showlegend: false, legendgroup: g.key,
            line: { color: rgba(g.color, 0.22), width: 1 }, hoverinfo: "skip", connectgaps: false });
          traces.push(...band(x, sm, rollingStd(series[0], smooth), g.color, { legendgroup: g.key, opacity: 0.1 }));
          traces.push({ x, y: sm, mode: "lines", name, legendgroup: g.key,
            line: { color: g.color, width: 2.2 }, hovertemplate: `%{y:.3f}<extra>${name}</extra>` });
        } else {
          const sm = acrossSeries(series.map((s) => rolling(s, smooth)));
          const raw = acrossSeries(series);
          traces.push({ x, y: raw.mean, mode: "lines", name: `${name} raw`, showlegend: false, legendgroup: g.key,
            line: { color: rgba(g.color, 0.22), width: 1 }, hoverinfo: "skip" });
          traces.push(...band(x, sm.mean, sm.std, g.color, { legendgroup: g.key }));
          traces.push({ x, y: sm.mean, mode: "lines", name, legendgroup: g.key, line: { color: g.color, width: 2.2 },
            hovertemplate: `%{y:.3f}<extra>${name} (mean of ${series.length})</extra>` });
        }
      }
      plot(el, traces, {
        uirevision: `compare-${m}`, hovermode: "x unified",
        xaxis: { title: { text: "episode" } }, yaxis: { title: { text: METRIC_LABEL[m].toLowerCase() } },
      });
    });
  }

  function drawHist(el) {
    const hg = groups.map((g) => ({
      name: g.label, color: g.color, norm: "percent",
      values: g.runs.flatMap((r) => (data.evals.get(r.id) ? data.evals.get(r.id).trials.map((t) => t.score) : [])),
    })).filter((g) => g.values.length);
    plot(el, histogramTraces(hg, { opacity: 0.5 }), {
      barmode: "overlay", uirevision: "compare-hist",
      xaxis: { title: { text: "discounted system score" } }, yaxis: { title: { text: "% of trials" } },
    });
  }

  function drawBars(els, stats) {
    const names = stats.map((s) => s.label);
    const colors = stats.map((s) => s.color);
    const spec = [
      ["score", "mean score", (s) => s.score.mean, (s) => s.score.lo, (s) => s.score.hi, ".3f"],
      ["failure", "failure rate", (s) => s.failure.p, (s) => s.failure.lo, (s) => s.failure.hi, ".1%"],
      ["completion", "first completion step", (s) => s.completion.mean, (s) => s.completion.lo, (s) => s.completion.hi, ".1f"],
    ];
    spec.forEach(([, title, m, lo, hi, fmt], i) => {
      const y = stats.map(m);
      plot(els[i], [{
        type: "bar", x: names, y, marker: { color: colors }, error_y: ciErrors(y, stats.map(lo), stats.map(hi)),
        hovertemplate: `%{x}<br>${title}: %{y:${fmt}}<extra></extra>`, showlegend: false,
      }], {
        uirevision: `bars-${i}`, title: { text: title, font: { size: 12.5 }, x: 0.02, y: 0.97 },
        margin: { l: 44, r: 6, t: 30, b: 30 },
        xaxis: { showticklabels: false, ticks: "" }, yaxis: { tickformat: fmt === ".1%" ? ".0%" : "", rangemode: "tozero" },
      });
    });
  }

  load();
  return () => {
    loadSeq += 1;
    clearTimeout(refreshTimer);
  };
}
