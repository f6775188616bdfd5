// Compare runs: overlaid learning curves (belief reward and system score) with a smoothing slider and the
// raw curve faint behind; seeds of one configuration grouped as mean ± std bands; overlaid evaluation
// histograms; bars of mean score (95% CI), failure rate and first completion step. The groups and every
// statistic (rolling means, across-seed bands, pooled t / Wilson intervals) are the server's, from
// GET /api/compare; the page draws them. The state (runs, smoothing, metric, grouping) lives in the URL,
// so a copied link reopens the same comparison.
import { api, csvUrl, mapLimit, runDetail } from "./api.js";
import { chartBox, color, dataOf, plot } from "./charts.js";
import { addRunBox } from "./compare/addrun.js";
import { BARS, barTrace, curveTraces, METRIC_LABEL, summaryTable } from "./compare/draw.js";
import { csvButton, csvLink } from "./csv.js";
import { card, emptyState, fill, h, icon } from "./dom.js";
import { histogramTraces } from "./run.js";
import { scenarioText, teamText } from "./runs.js";
import { idList, replaceParams } from "./state/url.js";

const METRICS = {
  both: ["system_score", "belief_reward"],
  system: ["system_score"],
  belief: ["belief_reward"],
};
const ACTIVE = new Set(["queued", "running"]);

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
  const addRun = addRunBox({ compared: () => ids, onPick: (v) => {
    if (ids.includes(v)) return;
    ids = [...ids, v].slice(0, 20);
    saveUrl();
    load();
  } });
  const chips = h("div", { class: "legend-chips", id: "compare-chips" });
  const controls = h("div", { class: "card", id: "compare-controls" },
    chips,
    h("div", { class: "controls" },
      h("div", { class: "field" }, h("label", { for: "smooth" }, "Smoothing (rolling mean, episodes)"), h("div", { class: "slider" }, slider, out)),
      h("div", { class: "field" }, h("label", { for: "metric" }, "Curves"), metricSel),
      h("div", { class: "field" }, h("span", { class: "label" }, "Seeds"), h("label", { class: "check", for: "group-seeds" }, groupBox, "group seeds of one configuration")),
      addRun.el));
  const body = h("div", { class: "stack", id: "compare-body" });
  root.append(h("div", { class: "stack" }, controls, body));

  function saveUrl() {
    replaceParams({ runs: ids, smooth: smooth === 20 ? null : smooth, metric: metric === "both" ? null : metric, group: grouped ? null : "0" });
  }

  // The server smooths: a new window is a new request (the last one wins), and only the curves are redrawn.
  let smoothTimer = null;
  slider.addEventListener("input", () => {
    smooth = Number(slider.value);
    out.textContent = String(smooth);
    saveUrl();
    clearTimeout(smoothTimer);
    smoothTimer = setTimeout(() => refresh({ curvesOnly: true }), 120);
  });
  metricSel.addEventListener("change", () => {
    metric = metricSel.value;
    saveUrl();
    renderAll();
  });
  groupBox.addEventListener("change", () => {
    grouped = groupBox.checked;
    saveUrl();
    refresh({ curvesOnly: false });
  });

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
      const compare = await api.compare(ids, smooth, grouped);
      const details = new Map();
      await mapLimit(compare.runs, 6, async (r) => details.set(r.id, await runDetail(r.id)));
      // the trials themselves, for the histograms (the summaries are in `compare`)
      const evals = new Map();
      await mapLimit(compare.runs.filter((r) => compare.evaluations[String(r.id)]), 4, async (r) => {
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
    if (data && data.compare.runs.some((r) => ACTIVE.has(r.status))) refreshTimer = setTimeout(() => refresh({ curvesOnly: true }), 3000);
  }
  let refreshSeq = 0;
  async function refresh({ curvesOnly }) {
    const seq = loadSeq;
    const mine = ++refreshSeq;
    try {
      const compare = await api.compare(ids, smooth, grouped);
      if (seq !== loadSeq || mine !== refreshSeq || !data) return;
      const evalKey = (c) => c.runs.map((r) => `${r.id}:${r.status}:${r.summary.eval_id ?? ""}`).join(",");
      if (evalKey(compare) !== evalKey(data.compare) && !compare.runs.some((r) => ACTIVE.has(r.status))) {
        load(); // finished and evaluated: fetch the trials and redraw everything once
        return;
      }
      data.compare = compare;
      if (curvesOnly && compare.groups.length === groups.length) {
        groups = colouredGroups();
        drawCurves();
        for (const a of curveCsvs) a.href = csvUrl.compare(ids, smooth, grouped);
      } else {
        renderAll();
      }
    } catch (e) {
      console.warn("compare refresh:", e.message);
    }
    scheduleRefresh();
  }

  // ---- rendering ------------------------------------------------------------------------------
  let curveEls = [];
  let curveCsvs = [];
  let groups = [];

  const colouredGroups = () => data.compare.groups.map((g, i) => ({ ...g, color: color(i) }));
  const teamOf = (id) => (data.details.get(id) ? teamText(data.details.get(id).config) : "");

  function renderAll() {
    if (!data) return;
    groups = colouredGroups();
    const runs = data.compare.runs;
    fill(chips, h("span", { class: "small muted" }, `${runs.length} run${runs.length > 1 ? "s" : ""}:`),
      ...runs.map((r) => {
        const g = groups.find((x) => x.run_ids.includes(r.id));
        const d = data.details.get(r.id);
        return h("span", { class: "chip", title: d ? `${teamText(d.config)} — ${scenarioText(d.config)}` : "" },
          h("span", { class: "swatch", style: { background: g ? g.color : "transparent" } }),
          h("a", { href: `#/run/${r.id}` }, `#${r.id} ${r.label}`), h("span", { class: "faint small" }, `s${r.seed}`),
          h("button", { type: "button", "aria-label": `Remove run ${r.id} from the comparison`, onclick: () => {
            ids = ids.filter((x) => x !== r.id);
            saveUrl();
            load();
          } }, icon("x")));
      }));

    const metrics = METRICS[metric];
    curveCsvs = metrics.map(() => csvLink(csvUrl.compare(ids, smooth, grouped), "CSV", "Download the aligned curves as CSV"));
    curveEls = metrics.map((m, i) => chartBox(`${METRIC_LABEL[m]} learning curves`, { id: `curve-${m}`, cls: "tall", data: curveCsvs[i] }));
    const curveCards = metrics.map((m, i) => card(`${METRIC_LABEL[m]} during training`, {
      id: `card-${m}`, sub: `${m === "belief_reward" ? "from the agents' beliefs" : "from the true state"} · band ± std`,
      actions: curveCsvs[i],
      body: h("div", { class: "card-b" }, curveEls[i]),
    }));
    const evaluated = groups.filter((g) => g.summary.trials);
    const histCsvBtn = csvButton(() => histCsv(), "CSV", "Download every evaluation trial shown as CSV");
    const histEl = chartBox("Evaluation score histograms", { id: "compare-hist", data: histCsvBtn });
    const summaryHref = csvUrl.compareSummary(ids, grouped);
    const barsCsv = csvLink(summaryHref, "CSV", "Download the bar values as CSV");
    const barEls = [["score", "Mean score"], ["failure", "Failure rate"], ["completion", "First completion step"]].map(([k, t]) =>
      chartBox(`${t} by configuration, with 95% CI`, { id: `bars-${k}`, data: barsCsv }));

    fill(body,
      h("div", { class: metrics.length > 1 ? "grid two" : "stack" }, curveCards),
      evaluated.length ? h("div", { class: "grid two" },
        card("Evaluation scores", { id: "card-hist", sub: grouped ? "trials pooled over seeds" : "per run",
          actions: histCsvBtn,
          body: h("div", { class: "card-b" }, histEl) }),
        card("Results with 95% CI", { id: "card-bars", sub: "mean score · failure rate · first completion step",
          actions: barsCsv,
          body: h("div", { class: "card-b grid three", style: { gap: "6px" } }, barEls) }))
        : card("Evaluation", { body: emptyState("None of these runs is evaluated yet", "Open a run and evaluate it, or train with “Evaluate after training”.") }),
      card("Summary", { id: "card-summary", sub: "pooled over each configuration's evaluation trials",
        actions: csvLink(summaryHref, "CSV", "Download the summary table as CSV"),
        body: h("div", { class: "table-wrap" }, summaryTable(groups, data.compare.evaluations, teamOf)) }));

    drawCurves();
    if (evaluated.length) {
      drawHist(histEl);
      drawBars(barEls, evaluated);
    }
  }

  function histCsv() {
    const rows = [];
    for (const g of groups) {
      for (const id of g.run_ids) {
        const ev = data.evals.get(id);
        if (!ev) continue;
        const seed = g.seeds[g.run_ids.indexOf(id)];
        for (const t of ev.trials) rows.push({ group: g.label, run_id: id, seed, eval_id: ev.eval_id, ...t });
      }
    }
    return { name: `htlab-compare-${ids.join("-")}-trials.csv`, columns: ["group", "run_id", "seed", "eval_id", "trial", "score", "completion_step", "failed", "completion_score"], rows };
  }

  function drawCurves() {
    if (!data) return;
    const x = data.compare.episode;
    METRICS[metric].forEach((m, idx) => {
      plot(curveEls[idx], curveTraces(groups, x, m), {
        uirevision: `compare-${m}`, hovermode: "x unified",
        xaxis: { title: { text: "episode" } }, yaxis: { title: { text: METRIC_LABEL[m].toLowerCase() } },
      });
    });
  }

  function drawHist(el) {
    const hg = groups.map((g) => ({
      name: g.label, color: g.color, norm: "percent",
      values: g.run_ids.flatMap((id) => (data.evals.get(id) ? data.evals.get(id).trials.map((t) => t.score) : [])),
    })).filter((g) => g.values.length);
    plot(el, histogramTraces(hg, { opacity: 0.5 }), {
      barmode: "overlay", uirevision: "compare-hist",
      xaxis: { title: { text: "discounted system score" } }, yaxis: { title: { text: "% of trials" } },
    });
  }

  function drawBars(els, evaluated) {
    BARS.forEach((spec, i) => {
      const [, title, , , , fmt] = spec;
      plot(els[i], [barTrace(evaluated, spec)], {
        uirevision: `bars-${i}`, title: { text: title, font: { size: 12.5 }, x: 0.02, y: 0.97 },
        margin: { l: 44, r: 6, t: 30, b: 30 },
        xaxis: { showticklabels: false, ticks: "" }, yaxis: { tickformat: fmt === ".1%" ? ".0%" : "", rangemode: "tozero" },
      });
    });
  }

  load();
  return () => {
    loadSeq += 1;
    addRun.stop();
    clearTimeout(refreshTimer);
    clearTimeout(smoothTimer);
  };
}
