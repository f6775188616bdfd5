// Studies: the paper's figures (Sec. III) from study jobs — Fig. 4 learning curves and histograms, the
// sweeps of Fig. 5, 6 and 8 with 95% CIs, Fig. 7's belief-vs-system curves — and the claims table that
// sets each claim of the paper beside the measured result; beside every variant its baselines (the optimum
// first, then the planner) and its shares of the potential and of the planner, where the server has them
// (study_baselines.js).
import { api, csvUrl, poll } from "./api.js";
import { band, chartBox, ciErrors, color, dataOf, plot, SERIES } from "./charts.js";
import { csvButton, csvLink } from "./csv.js";
import { card, emptyState, fill, h, icon, statusPill, toast } from "./dom.js";
import { ACTIVE, jobResults } from "./jobpage.js";
import { ago, ci, num, pct } from "./format.js";
import { replaceParams } from "./state/url.js";
import { baselinesTable } from "./study_baselines.js";
import { referenceNote, robustnessCard, verdictBadge } from "./study_claims.js";

const CURVES_FIRST = /^fig4|^fig7/;

function valueLines(v, prefix = "") {
  if (v === null || v === undefined) return [];
  if (typeof v === "number") return [`${prefix}${num(v, 3)}`];
  if (typeof v !== "object") return [`${prefix}${v}`];
  if ("mean" in v) return [`${prefix}${num(v.mean, 3)}${v.ci95 ? ` ${ci(v.ci95)}` : ""}`];
  return Object.entries(v).flatMap(([k, x]) => (typeof x === "object" && x !== null && !("mean" in x)
    ? [h("div", { class: "faint" }, k), ...valueLines(x, "  ")] : valueLines(x, `${prefix}${k}: `)));
}

/** The CSV control `ctl`, after pointing chart `el` at it. */
function withData(el, ctl) {
  dataOf(el, ctl);
  return ctl;
}

export function mount(root, { params }) {
  let selected = params.job ? Number(params.job) : null;
  let list = [];
  let presets = null;
  let stopList = null;

  root.append(h("div", { class: "page-head" },
    h("div", {}, h("h1", {}, "Studies"),
      h("p", {}, "The paper's studies of Section III as presets. Run one (quick: minutes; full: the paper's "
        + "episode and trial counts), then read its figures and check each claim against our measured result."))));

  const studySel = h("select", { id: "study-name" });
  const quick = h("input", { type: "checkbox", id: "study-quick", checked: true });
  const episodes = h("input", { type: "number", id: "study-episodes", min: 1, placeholder: "default", dataset: { field: "episodes" } });
  const seeds = h("input", { type: "number", id: "study-seeds", min: 1, max: 10, placeholder: "default", dataset: { field: "seeds" } });
  const trials = h("input", { type: "number", id: "study-trials", min: 1, placeholder: "default", dataset: { field: "trials" } });
  const about = h("div", { class: "small muted", id: "study-about" });
  // modelling variants to run the study under as well (the robustness table); "default" always runs
  const variantBox = h("div", { class: "stack", style: { gap: "4px" } });
  const variantSet = h("fieldset", { class: "field", id: "study-variants" },
    h("legend", {}, "Also under modelling variants (robustness table)"), variantBox);
  const launchBtn = h("button", { type: "button", class: "btn primary", id: "launch-study" }, icon("play"), "Run study");
  const msg = h("div", { role: "alert" });
  const f = (labelText, inp) => h("div", { class: "field" }, h("label", { for: inp.id }, labelText), inp);
  const form = card("Run a study", { id: "study-form", body: h("div", { class: "card-b stack", style: { gap: "12px" } },
    f("Study", studySel), about,
    h("label", { class: "check" }, quick, "Quick (reduced episodes and trials)"), variantSet,
    h("div", { class: "fields", style: { gridTemplateColumns: "1fr 1fr 1fr" } }, f("Episodes", episodes), f("Seeds", seeds), f("Trials", trials)),
    launchBtn, msg) });
  const listBox = h("div", { class: "study-list", id: "study-list" });
  const listErr = h("div", { role: "alert", id: "study-list-error" });
  const listCard = card("Study jobs", { id: "study-jobs", body: [listErr, listBox] });
  const content = h("div", { class: "stack", id: "study-content" });
  root.append(h("div", { class: "grid side-left" }, h("div", { class: "stack" }, form, listCard), content));

  function paintAbout() {
    const s = presets && presets.studies.find((x) => x.name === studySel.value);
    about.textContent = s ? `${s.title}. Variants: ${s.variants.join(", ")}; scenario ${s.scenario}.` : "";
    const mv = ((s && s.modelling_variants) || []).filter((v) => v.name !== "default");
    variantSet.hidden = !mv.length;
    fill(variantBox, ...mv.map((v) => h("label", { class: "check small", title: v.description },
      h("input", { type: "checkbox", value: v.name, dataset: { variant: v.name } }), `${v.name}: ${v.description}`)));
  }
  studySel.addEventListener("change", paintAbout);

  launchBtn.addEventListener("click", async () => {
    for (const el of form.querySelectorAll(".invalid")) el.classList.remove("invalid");
    for (const el of form.querySelectorAll(".field-error")) el.remove();
    fill(msg);
    const body = { kind: "study", study: studySel.value, quick: quick.checked };
    const chosen = [...variantBox.querySelectorAll("input:checked")].map((i) => i.value);
    if (chosen.length) body.variants = chosen;
    for (const [k, inp] of [["episodes", episodes], ["seeds", seeds], ["trials", trials]]) {
      if (inp.value.trim() !== "") body[k] = Number(inp.value);
      else if (inp.validity.badInput) body[k] = inp.value;
    }
    launchBtn.disabled = true;
    try {
      const job = await api.submit(body);
      toast(`Queued study job #${job.id} (${job.run_ids.length} runs)`, "ok");
      select(job.id);
      refreshList();
    } catch (e) {
      const el = form.querySelector(`[data-field="${e.field}"]`);
      if (el) {
        el.classList.add("invalid");
        el.closest(".field").append(h("div", { class: "field-error" }, e.detail.replace(/^[\w.]+: /, "")));
        el.focus();
      }
      fill(msg, h("div", { class: "notice err" }, e.detail));
    } finally {
      launchBtn.disabled = false;
    }
  });

  function select(id) {
    selected = id;
    replaceParams({ job: id });
    paintList();
    showSelected(true);
  }

  function paintList() {
    if (!list.length) {
      fill(listBox, emptyState("No studies yet", "Run one with the form above."));
      return;
    }
    const focusedId = document.activeElement && document.activeElement.dataset ? document.activeElement.dataset.study : null;
    fill(listBox, ...list.map((s) => {
      const spec = presets && presets.studies.find((x) => x.name === s.name);
      const btn = h("button", { type: "button", class: "item", "aria-current": s.job_id === selected ? "true" : "false",
        dataset: { study: String(s.job_id) }, onclick: () => select(s.job_id) },
      h("span", { class: "row between" }, h("span", { class: "t" }, `${spec ? spec.figure : s.name}${s.quick ? " · quick" : ""}`), statusPill(s.status)),
      h("span", { class: "small muted" }, `job #${s.job_id} · ${spec ? spec.title : s.name}`),
      ACTIVE.has(s.status) ? h("div", { class: "progress" }, h("span", { style: { width: `${(100 * s.progress).toFixed(1)}%` } }))
        : h("span", { class: "small faint" }, ago(s.finished_at || s.created_at)));
      return btn;
    }));
    if (focusedId) {
      const b = listBox.querySelector(`[data-study="${focusedId}"]`);
      if (b) b.focus();
    }
  }

  async function refreshList() {
    let res;
    try {
      res = await api.studies();
    } catch (e) {
      fill(listErr, h("p", { class: "notice err" }, `Could not load the study jobs: ${e.detail || e.message}. Trying again…`));
      return;
    }
    fill(listErr);
    list = res.items;
    if (selected === null && list.length) {
      const done = list.find((s) => s.has_results);
      selected = (done || list[0]).job_id;
    }
    paintList();
    showSelected(false);
  }

  // The selected study is one job-results page (jobpage.js) inside the content column: its own job card and
  // polling, the figures drawn once when it ends. The list beside it polls only the list.
  let shown = null; // {id, stop}
  function showSelected(force) {
    if (selected === null) {
      if (shown) shown.stop();
      shown = null;
      fill(content, card("No study selected", { body: emptyState("Nothing here yet", "Run a quick study: Fig. 4a takes a few minutes.") }));
      return;
    }
    if (!force && shown && shown.id === selected) return;
    if (shown) shown.stop();
    fill(content);
    shown = { id: selected, stop: jobResults(content, {
      id: selected, kind: "study", prefix: "study-job", level: 2, load: api.study,
      title: (j) => `Study job #${j}`,
      about: (job) => {
        const r = job.request || {};
        const spec = presets && presets.studies.find((x) => x.name === r.study);
        return `${spec ? `${spec.figure} — ${spec.title}` : r.study || r.name || "custom study"}${r.quick ? " · quick" : ""}`
          + `${(r.variants || []).length ? ` · also under ${r.variants.join(", ")}` : ""}`;
      },
      pendingText: "The figures appear here when the study finishes. Its runs train in the workers; see Jobs for live curves.",
      render: (box, st) => {
        if (selected === st.job_id) renderStudy(box, st);
      },
    }) };
  }

  function renderStudy(box, st) {
    const res = st.results;
    const blocks = [];
    for (const [name, study] of Object.entries(res.studies || {})) {
      blocks.push(...studyBlocks(st.job_id, name, study));
    }
    blocks.push(claimsCard(st.job_id, res.claims || []));
    if (res.robustness) blocks.push(robustnessCard(res.robustness));
    fill(box, ...blocks);
  }

  function studyBlocks(jobId, name, study) {
    const vs = study.variants || [];
    const p = study.protocol || {};
    const head = card(`${study.figure} — ${study.title}`, {
      id: `study-${name}`, sub: study.quick ? "quick" : "full",
      actions: csvLink(csvUrl.studySummary(jobId), "Summary CSV", "Download the per-variant summary as CSV"),
      body: h("div", { class: "card-b small muted" },
        `${vs.length} variants × ${study.seeds} seed${study.seeds > 1 ? "s" : ""}, ${study.episodes} training episodes, `
        + `${study.trials} evaluation trials each on scenario ${study.scenario}`
        + `${p.heavy ? "; heavy initial demands" : ""}${p.auxiliary ? "; auxiliary houses on in evaluation" : ""}`
        + `${p.sudden_event ? `; sudden event at step ${p.sudden_event}` : ""}${p.deadline ? `; failure if not done by step ${p.deadline}` : ""}.`
        + " Bars and points: mean with 95% CI.", referenceNote(study)),
    });
    const curves = vs.some((v) => v.curve) ? curvesCard(name, study) : null;
    const hist = vs.some((v) => v.histogram) ? histCard(name, study) : null;
    const sweep = sweepCard(name, study, jobId);
    const parts = CURVES_FIRST.test(name) ? [curves, hist, sweep] : [sweep, curves, hist];
    return [head, ...parts.filter(Boolean)];
  }

  function curvesCard(name, study) {
    const vs = study.variants.filter((v) => v.curve);
    if (/^fig7/.test(name)) {
      // Fig. 7: per u level, belief reward (blue) beside the reward the system would have given (green)
      const csv = csvButton(() => curveCsv(study), "CSV", "Download the curves as CSV");
      const els = vs.map((v) => chartBox(`${v.label}: belief and system reward`, { cls: "short", data: csv }));
      setTimeout(() => vs.forEach((v, i) => {
        const tr = [];
        for (const [m, c, label] of [["belief_reward", SERIES.belief, "belief reward"], ["system_score", SERIES.system, "system reward"]]) {
          const cv = v.curve[m];
          tr.push(...band(cv.episode, cv.mean, cv.std, c, { legendgroup: m }));
          tr.push({ x: cv.episode, y: cv.mean, mode: "lines", name: label, legendgroup: m, line: { color: c, width: 2 },
            hovertemplate: `%{y:.3f}<extra>${label}</extra>` });
        }
        plot(els[i], tr, { title: { text: `u = ${v.label}`, font: { size: 12.5 }, x: 0.02 }, margin: { l: 44, r: 8, t: 34, b: 40 },
          xaxis: { title: { text: "episode" } }, showlegend: false, hovermode: "x unified", uirevision: `fig7-${i}` });
      }));
      const key = (c, t) => h("span", { class: "row", style: { gap: "6px" } },
        h("span", { style: { width: "18px", height: "3px", background: c, borderRadius: "2px" } }), t);
      return card("Training curves", { sub: "mean ± std over seeds, per uniform prior level", id: `curves-${name}`,
        actions: h("div", { class: "row" }, h("span", { class: "row small muted", style: { gap: "14px", marginRight: "8px" } },
          key(SERIES.belief, "belief reward"), key(SERIES.system, "reward the system would give")), csv),
        body: h("div", { class: "card-b grid three" }, els) });
    }
    const csv = csvButton(() => curveCsv(study), "CSV", "Download the curves as CSV");
    const el = chartBox(`${study.figure} learning curves`, { cls: "tall", data: csv });
    const metricSel = h("select", { "aria-label": "Curve metric" }, h("option", { value: "belief_reward" }, "belief reward (training reward)"),
      h("option", { value: "system_score" }, "system score"));
    const draw = () => {
      const m = metricSel.value;
      const tr = [];
      const opacity = vs.length > 4 ? 0.07 : 0.14;
      vs.forEach((v, i) => {
        const cv = v.curve[m];
        tr.push(...band(cv.episode, cv.mean, cv.std, color(i), { legendgroup: v.label, opacity }));
        tr.push({ x: cv.episode, y: cv.mean, mode: "lines", name: `${study.x_label} = ${v.x}`, legendgroup: v.label,
          line: { color: color(i), width: 2 }, hovertemplate: `%{y:.3f}<extra>${v.label}</extra>` });
      });
      plot(el, tr, { xaxis: { title: { text: "episode" } }, yaxis: { title: { text: m.replace("_", " ") } }, hovermode: "x unified",
        uirevision: `curves-${name}` });
    };
    metricSel.addEventListener("change", draw);
    setTimeout(draw);
    return card("Learning curves", { id: `curves-${name}`, sub: "mean ± std over seeds",
      actions: h("div", { class: "row" }, metricSel, csv),
      body: h("div", { class: "card-b" }, el) });
  }

  function curveCsv(study) {
    const rows = [];
    for (const v of study.variants.filter((x) => x.curve)) {
      const b = v.curve.belief_reward;
      const s = v.curve.system_score;
      b.episode.forEach((e, i) => rows.push({ variant: v.label, x: v.x, episode: e, belief_reward_mean: b.mean[i],
        belief_reward_std: b.std[i], system_score_mean: s.mean[i], system_score_std: s.std[i] }));
    }
    return { name: `htlab-study-${study.name}-curves.csv`, rows,
      columns: ["variant", "x", "episode", "belief_reward_mean", "belief_reward_std", "system_score_mean", "system_score_std"] };
  }

  function histCard(name, study) {
    const vs = study.variants.filter((v) => v.histogram);
    const el = chartBox(`${study.figure} evaluation histograms`);
    setTimeout(() => plot(el, vs.map((v, i) => {
      const e = v.histogram.edges;
      const total = v.histogram.counts.reduce((a, b) => a + b, 0) || 1;
      return { type: "bar", x: e.slice(0, -1).map((lo, k) => (lo + e[k + 1]) / 2), y: v.histogram.counts.map((c) => (100 * c) / total),
        width: e.slice(0, -1).map((lo, k) => e[k + 1] - lo), name: `${study.x_label} = ${v.x}`, opacity: 0.5,
        marker: { color: color(i), line: { width: 0 } }, hovertemplate: `${v.label}: %{y:.1f}%<extra></extra>` };
    }), { barmode: "overlay", xaxis: { title: { text: "discounted system score" } }, yaxis: { title: { text: "% of trials" } },
      uirevision: `hist-${name}` }));
    return card("Evaluation histograms", { id: `hist-${name}`, sub: `${study.trials} trials per seed`,
      actions: withData(el, csvButton(() => {
        const rows = [];
        for (const v of vs) {
          v.histogram.counts.forEach((c, k) => rows.push({ variant: v.label, x: v.x, bin_low: v.histogram.edges[k], bin_high: v.histogram.edges[k + 1], count: c }));
        }
        return { name: `htlab-study-${study.name}-histograms.csv`, columns: ["variant", "x", "bin_low", "bin_high", "count"], rows };
      }, "CSV", "Download the histograms as CSV")),
      body: h("div", { class: "card-b" }, el) });
  }

  function sweepCard(name, study, jobId) {
    const vs = study.variants;
    const xs = vs.map((v) => String(v.x));
    const csv = csvLink(csvUrl.studySummary(jobId), "CSV", "Download the per-variant summary as CSV");
    const els = ["Mean score", "Failure rate", "First completion step"].map((t) =>
      chartBox(`${study.figure}: ${t.toLowerCase()} by ${study.x_label}`, { cls: "short", data: csv }));
    const numeric = vs.every((v) => typeof v.x === "number");
    const kind = numeric && vs.length > 3 ? "line" : "bar";
    const specs = [
      ["mean score", vs.map((v) => v.mean), vs.map((v) => (v.ci95 ? v.ci95[0] : null)), vs.map((v) => (v.ci95 ? v.ci95[1] : null)), ".3f"],
      ["failure rate", vs.map((v) => v.failure_rate), vs.map((v) => (v.failure_ci95 ? v.failure_ci95[0] : null)), vs.map((v) => (v.failure_ci95 ? v.failure_ci95[1] : null)), ".1%"],
      ["first completion step (± std)", vs.map((v) => v.completion_step_mean ?? null),
        vs.map((v) => (v.completion_step_mean === null || v.completion_step_mean === undefined ? null : v.completion_step_mean - (v.completion_step_std || 0))),
        vs.map((v) => (v.completion_step_mean === null || v.completion_step_mean === undefined ? null : v.completion_step_mean + (v.completion_step_std || 0))), ".1f"],
    ];
    const order = /^fig8/.test(name) ? [1, 0, 2] : [0, 1, 2];
    setTimeout(() => order.forEach((k, i) => {
      const [title, m, lo, hi, fmt] = specs[k];
      const col = color(k === 0 ? 0 : k === 1 ? 2 : 3);
      const trace = kind === "line"
        ? { type: "scatter", mode: "lines+markers", x: xs, y: m, line: { color: col, width: 2 }, marker: { size: 7, color: col } }
        : { type: "bar", x: xs, y: m, marker: { color: vs.map((_, j) => color(j)) } };
      const none = m.every((y) => y === null || y === undefined);
      plot(els[i], [{ ...trace, error_y: ciErrors(m, lo, hi), hovertemplate: `${study.x_label} %{x}<br>${title}: %{y:${fmt}}<extra></extra>` }], {
        title: { text: title, font: { size: 12.5 }, x: 0.02 }, margin: { l: 48, r: 8, t: 34, b: 40 },
        annotations: none ? [{ text: "no trial completed every task", showarrow: false, xref: "paper", yref: "paper", x: 0.5, y: 0.55,
          font: { size: 12 } }] : [],
        xaxis: { type: "category", title: { text: study.x_label } }, yaxis: { tickformat: fmt === ".1%" ? ".0%" : "", rangemode: "tozero" },
        uirevision: `sweep-${name}-${k}`,
      });
    }));
    return card(`${study.figure}: results by ${study.x_label}`, { id: `sweep-${name}`, sub: "95% CI",
      actions: csv,
      body: [h("div", { class: "card-b grid three", style: { gap: "8px" } }, els), baselinesTable(name, study)] });
  }

  function claimsCard(jobId, claims) {
    return card("Claims of the paper", { id: "claims", sub: "each claim beside our measured result",
      actions: csvLink(csvUrl.studyClaims(jobId), "CSV", "Download the claims table as CSV"),
      body: claims.length ? h("div", { class: "table-wrap" }, h("table", { class: "data top", id: "claims-table" },
        h("caption", { class: "sr-only" }, "Claims of the paper and our measured results"),
        h("thead", {}, h("tr", {}, ...["Claim", "Statement", "Measured", "Verdict", "Note"].map((t) => h("th", { scope: "col" }, t)))),
        h("tbody", {}, claims.map((c) => h("tr", {},
          h("th", { scope: "row" }, h("strong", {}, c.id)),
          h("td", {}, c.statement, h("div", { class: "small faint" }, c.metric)),
          h("td", { class: "small mono", style: { whiteSpace: "pre" } }, valueLines(c.values).map((l) => (typeof l === "string" ? h("div", {}, l) : l))),
          h("td", {}, verdictBadge(c), h("div", { class: "small faint" }, `estimates ${c.agrees ? "agree" : "differ"}`)),
          h("td", { class: "claim-note" }, c.note || "")))))) : emptyState("No claims", "This study states none."),
    });
  }

  api.presets().then((p) => {
    presets = p;
    fill(studySel, ...p.studies.map((s) => h("option", { value: s.name }, `${s.figure} — ${s.title}`)));
    paintAbout();
    paintList();
  }).catch((e) => fill(msg, h("div", { class: "notice err" }, e.message)));

  stopList = poll(refreshList, () => (list.some((s) => ACTIVE.has(s.status)) ? 2000 : 8000));
  return () => {
    stopList();
    if (shown) shown.stop();
  };
}
