// One run: its live learning curve, its evaluation (histogram against the baselines, the optimum and the planner
// each saying what it knows, each score's share of the potential and of the planner), a form to evaluate it again under another protocol, its full config
// (open it in the composer to vary it), and its label and tags (PATCH /api/runs/{id}).
import { api, csvUrl, forgetRun, poll } from "./api.js";
import { chartBox, color, plot } from "./charts.js";
import { loadConfig } from "./composer.js";
import { csvButton, csvLink, download } from "./csv.js";
import { announce, card, emptyState, fill, h, icon, nextId, statusPill, toast } from "./dom.js";
import { BASELINE_COLORS, FRACTION_HELP, fractionText, hasFraction, hasPlannerFraction, knowsNote, knowsText, PLANNER_FRACTION_HELP,
  plannerFractionText, policyName, policyRows, potentialNote } from "./evaluation.js";
import { ci, num, pct, stamp } from "./format.js";
import { liveCurve } from "./livecurve.js";
import { replayOnClick, replayPicker } from "./replay/entry.js";
import { scenarioText, teamText } from "./runs.js";
import { go } from "./state/url.js";

const ACTIVE = new Set(["queued", "running"]);

export function histogramTraces(groups, { nbins = 30, opacity = 0.55 } = {}) {
  const all = groups.flatMap((g) => g.values);
  if (!all.length) return [];
  const lo = Math.min(...all);
  const hi = Math.max(...all);
  const size = hi > lo ? (hi - lo) / nbins : 1;
  return groups.map((g) => ({
    type: "histogram", x: g.values, name: g.name, opacity: g.opacity ?? opacity, marker: { color: g.color, line: { width: 0 } },
    xbins: { start: lo, end: hi + size * 0.001, size }, histnorm: g.norm || "", legendgroup: g.name,
    hovertemplate: `${g.name}<br>score %{x}<br>%{y}<extra></extra>`,
  }));
}

export function mount(root, { arg }) {
  const id = Number(arg);
  if (!Number.isInteger(id) || id < 1) {
    root.append(emptyState("No such run", "Pick one on the Runs page."));
    return null;
  }
  let run = null;
  let stopCurve = null;
  let evalShownFor = null;
  let pendingEval = null;
  const title = h("h1", {}, `Run #${id}`);
  const subtitle = h("p", {});
  const actions = h("div", { class: "actions" });
  root.append(h("div", { class: "page-head" }, h("div", {}, title, subtitle), actions));
  const stats = h("div", { class: "stat-row", id: "run-stats" });
  const curveCsv = csvLink(csvUrl.curve(id), "CSV", `Download the learning curve of run ${id} as CSV`);
  const chart = chartBox(`Learning curve of run ${id}`, { id: "run-curve", cls: "tall", data: curveCsv });
  const progress = h("span", { class: "small muted", id: "run-progress" });
  const curveCard = card("Learning curve", {
    id: "curve-card", sub: "raw per episode, faint; rolling mean of 20",
    actions: h("div", { class: "row" }, progress, curveCsv),
    body: [stats, h("div", { class: "card-b" }, chart)],
  });
  const evalBody = h("div", {});
  const evalActions = h("div", { class: "row" });
  const evalCard = card("Evaluation", { id: "eval-card", sub: "score per trial, team against the baselines", actions: evalActions, body: evalBody });
  const evalForm = h("div", {});
  const configBody = h("div", {});
  const configActions = h("div", { class: "row" });
  const tagsBody = h("div", {});
  root.append(h("div", { class: "grid two" },
    h("div", { class: "stack" }, curveCard, card("Configuration", { id: "config-card", actions: configActions, body: configBody }),
      card("Label and tags", { id: "tags-card", sub: "a tag filters the Runs list", body: tagsBody })),
    h("div", { class: "stack" }, evalCard, card("Evaluate again", { id: "evaluate-card", body: evalForm }))));

  function paintHead() {
    fill(title, `Run #${run.id} · ${run.label || run.preset || "custom"}  `, statusPill(run.status));
    subtitle.textContent = `${teamText(run.config)} — ${scenarioText(run.config)} — seed ${run.seed}, `
      + `${run.config.reward} reward, ${run.episodes_total} episodes; code ${run.code_version}`;
    fill(actions, 
      h("a", { class: "btn", href: `#/compare?runs=${run.id}` }, icon("compare"), "Compare"),
      h("button", { type: "button", class: "btn", id: "open-in-composer", onclick: () => {
        loadConfig(run.config, `${run.label || "run"}-variant`);
        go("compose");
      } }, icon("edit"), "Open in composer"),
      h("button", { type: "button", class: "btn ghost danger", disabled: ACTIVE.has(run.status), onclick: async () => {
        if (!window.confirm(`Delete run #${run.id}, its curve, evaluations and checkpoint?`)) return;
        try {
          await api.deleteRun(run.id);
          forgetRun(run.id);
          toast(`Deleted run #${run.id}`, "ok");
          go("runs");
        } catch (e) {
          toast(e.message, "err");
        }
      } }, icon("trash"), "Delete"));
  }

  function paintStats() {
    const s = run.summary || {};
    const stat = (labelText, value, sub) => h("div", { class: "stat" }, h("div", { class: "label" }, labelText),
      h("div", { class: "value" }, value), h("div", { class: "sub" }, sub || " "));
    const of = (f, what) => (f !== undefined && f !== null ? `, ${pct(f)} of ${what}` : "");
    const frac = of(s.potential_fraction, "potential") + of(s.planner_fraction, "planner");
    fill(stats,
      stat("Mean score", num(s.mean_score, 2), s.score_ci95 ? `95% CI ${ci(s.score_ci95)}${frac}` : "not evaluated yet"),
      stat("Failure rate", pct(s.failure_rate, 1), s.eval_trials ? `${s.eval_trials} trials` : ""),
      stat("First completion step", num(s.completion_step_mean, 1), "mean over completed trials"),
      stat("Training score", num(s.score_last20, 2), "system score, last 20 episodes"));
  }

  function paintConfig() {
    const c = run.config;
    const rows = c.team.agents.map((a, i) => h("tr", {},
      h("th", { scope: "row" }, a.name || `a${i}`), ...["fire", "rescue", "sensing", "comm"].map((k) => h("td", { class: "num" }, String(a[k]))),
      h("td", {}, a.theta === null ? "rational" : `θ = ${a.theta}`), h("td", { class: "num" }, String(a.b_th)),
      h("td", { class: "num" }, String(a.u)), h("td", { class: "num" }, String(a.w))));
    const sc = c.scenario;
    fill(configBody, 
      h("div", { class: "table-wrap" }, h("table", { class: "data" },
        h("caption", { class: "sr-only" }, "Agents of the team"),
        h("thead", {}, h("tr", {}, ...["Agent", "Fire", "Rescue", "Sensing", "Comm", "Decision", "b_th", "u", "w"].map((t, i) =>
          h("th", { scope: "col", class: i && i < 5 || i > 5 ? "num" : "" }, t)))),
        h("tbody", {}, rows))),
      h("div", { class: "card-b" }, h("dl", { class: "kv" },
        h("dt", {}, "Scenario"), h("dd", {}, `${sc.name || "custom"} — ${scenarioText(c)}`),
        h("dt", {}, "Demands"), h("dd", {}, `${sc.rescue ? "fire and rescue" : "fire"}, levels 0..${sc.levels - 1}, discount ${sc.discount}`),
        h("dt", {}, "Comm channel"), h("dd", {}, sc.comm.channel),
        h("dt", {}, "Training"), h("dd", {}, `${c.episodes} episodes, seed ${c.seed}, ${c.reward} reward`),
        h("dt", {}, "Learner"), h("dd", {}, `${c.learner.algorithm || "paper"}: hidden ${c.learner.hidden.join("×")}, lr ${c.learner.lr}, batch ${c.learner.batch_size}, `
          + `ε ${c.learner.eps_start}→${c.learner.eps_end}`),
        h("dt", {}, "Created"), h("dd", {}, stamp(run.created_at)))));
    fill(configActions, csvButton(() => ({
      name: `htlab-run${run.id}-team.csv`, columns: ["agent", "name", "fire", "rescue", "sensing", "comm", "theta", "b_th", "u", "w"],
      rows: c.team.agents.map((a, i) => ({ agent: i + 1, ...a, theta: a.theta ?? "rational" })),
    }), "Team CSV", "Download the team as CSV"), h("button", { type: "button", class: "btn sm ghost csv", title: "Download the config as JSON",
      onclick: () => download(`htlab-run${run.id}-config.json`, `${JSON.stringify(run.config, null, 2)}\n`, "application/json") },
    icon("download"), "JSON"));
  }

  async function paintEvaluation() {
    const evalId = run.summary && run.summary.eval_id;
    const key = `${evalId}`;
    if (evalShownFor === key) return;
    evalShownFor = key;
    if (!evalId && !(run.evaluations && run.evaluations.length)) {
      fill(evalActions);
      fill(evalBody, emptyState("Not evaluated yet",
        ACTIVE.has(run.status) ? "The evaluation runs when training finishes, if it was asked for." : "Evaluate it with the form below."));
      return;
    }
    const ev = await api.evaluation(id);
    const potential = ev.summary.potential || null;
    const planner = ev.summary.planner || null;
    const about = (k) => (k === "optimum" ? potential : k === "planner" ? planner : null);
    // baselines light behind, the team strong on top
    const groups = [...Object.entries(ev.baseline_trials).map(([k, v]) => ({ name: `${policyName(k, potential, planner)} (baseline)`,
      values: v.map((t) => t.score), color: BASELINE_COLORS[k] || "#999", opacity: 0.35, policy: k, rows: v })),
    { name: "team", values: ev.trials.map((t) => t.score), color: color(0), opacity: 0.8, policy: "team", rows: ev.trials }];
    const s = ev.summary.team;
    const policies = policyRows(ev.summary);
    const withFraction = hasFraction(policies.map(([, v]) => v));
    const withPlanner = hasPlannerFraction(policies.map(([, v]) => v)); // old summaries have none: no column
    const rows = policies.map(([k, v]) => h("tr", { dataset: { policy: k } },
      h("th", { scope: "row" }, k === "team" ? h("strong", { class: "policy" }, "team")
        : h("span", { class: "policy" }, policyName(k, potential, planner)), knowsNote(k, about(k))),
      h("td", { class: "num" }, num(v.mean, 3)),
      h("td", { class: "num small muted" }, ci(v.ci95)),
      withFraction ? h("td", { class: "num", dataset: { col: "potential" } }, fractionText(v)) : null,
      withPlanner ? h("td", { class: "num", dataset: { col: "of-planner" } }, plannerFractionText(v)) : null,
      h("td", { class: "num" }, pct(v.failure_rate, 1)),
      h("td", { class: "num" }, num(v.completion_step_mean, 1))));
    const p = ev.protocol;
    const summaryCsv = csvButton(() => ({
      name: `htlab-run${id}-eval${ev.eval_id}-summary.csv`,
      columns: ["policy", "trials", "mean", "ci95_low", "ci95_high", "std", "failure_rate", "completion_step_mean",
        ...(withFraction ? ["potential_fraction"] : []), ...(withPlanner ? ["planner_fraction"] : []), "knows"],
      rows: policies.map(([k, v]) => ({ policy: k, ...v, ci95_low: v.ci95[0], ci95_high: v.ci95[1], knows: knowsText(k, about(k)) })),
    }), "Summary CSV", "Download the evaluation summary as CSV");
    const trialsCsv = csvLink(csvUrl.evaluation(id, ev.eval_id), "Trials CSV", "Download every evaluation trial as CSV");
    const chartEl = chartBox("Histogram of evaluation scores, team against the baselines (click a bar to replay a trial in it)", { id: "eval-hist", data: trialsCsv });
    fill(evalBody,
      h("div", { class: "card-b", style: { paddingBottom: 0 } }, h("div", { class: "small muted" },
        `${p.trials} trials, seed ${p.seed}, horizon ${p.horizon}${p.heavy ? ", heavy start" : ""}${p.sudden_event ? `, sudden event at ${p.sudden_event}` : ""}`
        + `${p.deadline ? `, deadline ${p.deadline}` : ""}${p.auxiliary ? ", auxiliary houses on" : ""}`),
      potentialNote(potential, { id: "eval-potential" })),
      h("div", { class: "card-b" }, chartEl),
      h("div", { class: "table-wrap" }, h("table", { class: "data", id: "eval-summary" },
        h("caption", { class: "sr-only" }, "Evaluation summary: the team and the baselines"),
        h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Policy"), h("th", { scope: "col", class: "num" }, "Mean score"),
          h("th", { scope: "col", class: "num" }, "95% CI"),
          withFraction ? h("th", { scope: "col", class: "num", title: FRACTION_HELP }, "Of potential") : null,
          withPlanner ? h("th", { scope: "col", class: "num", title: PLANNER_FRACTION_HELP }, "Of planner") : null,
          h("th", { scope: "col", class: "num" }, "Failure"), h("th", { scope: "col", class: "num" }, "Completion step"))),
        h("tbody", {}, rows))),
      replayPicker(id, ev));
    fill(evalActions, summaryCsv, trialsCsv);
    await plot(chartEl, histogramTraces(groups), {
      barmode: "overlay", xaxis: { title: { text: "discounted system score" } }, yaxis: { title: { text: "trials" } },
      uirevision: `eval-${ev.eval_id}`,
    });
    replayOnClick(chartEl, id, groups); // a bar opens the replay of a trial in its bin
  }

  function paintEvalForm() {
    const trials = h("input", { type: "number", min: 1, max: 100000, value: "500", id: nextId("tr"), dataset: { field: "trials" } });
    const heavy = h("input", { type: "checkbox" });
    const sudden = h("input", { type: "number", min: 1, max: 500, placeholder: "none", id: nextId("se"), dataset: { field: "sudden_event" } });
    const deadline = h("input", { type: "number", min: 1, max: 500, placeholder: "horizon", id: nextId("dl"), dataset: { field: "deadline" } });
    const seed = h("input", { type: "number", min: 0, placeholder: "default", id: nextId("sd"), dataset: { field: "seed" } });
    const msg = h("div", {});
    const btn = h("button", { type: "button", class: "btn primary", id: "launch-evaluate" }, icon("play"), "Evaluate");
    const f = (labelText, inp, hint) => h("div", { class: "field" }, h("label", { for: inp.id }, labelText), inp, hint ? h("span", { class: "hint" }, hint) : null);
    fill(evalForm, h("div", { class: "card-b" },
      h("div", { class: "fields" },
        f("Trials", trials, "the paper uses 2000 / 1000"), f("Seed", seed),
        f("Sudden event at step", sudden, "fires jump to the top level"), f("Deadline", deadline, "failure if demands remain"),
        h("div", { class: "field full" }, h("label", { class: "check" }, heavy, "Heavy initial demands (≥ 3)"))),
      h("div", { class: "row", style: { marginTop: "12px" } }, btn, msg)));
    btn.addEventListener("click", async () => {
      for (const el of evalForm.querySelectorAll(".invalid")) el.classList.remove("invalid");
      for (const el of evalForm.querySelectorAll(".field-error")) el.remove();
      fill(msg);
      const v = (inp) => (inp.value.trim() === "" ? null : Number(inp.value));
      const body = { kind: "evaluate", run_id: id, trials: v(trials) ?? trials.value, heavy: heavy.checked };
      if (v(sudden) !== null) body.sudden_event = v(sudden);
      if (v(deadline) !== null) body.deadline = v(deadline);
      if (v(seed) !== null) body.seed = v(seed);
      btn.disabled = true;
      try {
        const job = await api.submit(body);
        pendingEval = job.id;
        toast(`Queued evaluation job #${job.id}`, "ok"); // the toasts are a polite live region
        fill(msg, h("span", { class: "small muted" }, `job #${job.id} queued…`));
      } catch (e) {
        const el = evalForm.querySelector(`[data-field="${e.field}"]`);
        if (el) {
          el.classList.add("invalid");
          el.closest(".field").append(h("div", { class: "field-error" }, e.detail.replace(/^[\w.]+: /, "")));
          el.focus();
        }
        fill(msg, h("span", { class: "field-error", role: "alert" }, e.detail));
      } finally {
        btn.disabled = false;
      }
    });
    return msg;
  }

  // The form is filled once (and after a save), never by a poll, so typing is not overwritten.
  const labelIn = h("input", { type: "text", id: "run-label", maxlength: 64, dataset: { field: "label" } });
  const tagsIn = h("input", { type: "text", id: "run-tags", dataset: { field: "tags" }, "aria-describedby": "run-tags-hint" });
  const chipsEl = h("div", { class: "run-tags", id: "run-tag-chips" });
  const tagsMsg = h("div", { id: "tags-msg" });
  const saveBtn = h("button", { type: "button", class: "btn", id: "save-tags" }, "Save");
  function paintTagChips() {
    fill(chipsEl, run.tags.length ? run.tags.map((t) => h("a", { class: "chip", href: `#/runs?tag=${encodeURIComponent(t)}`,
      title: `Runs tagged ${t}` }, `#${t}`)) : h("span", { class: "small muted" }, "No tags yet."));
  }
  function paintTagForm() {
    labelIn.value = run.label;
    tagsIn.value = run.tags.join(" ");
    paintTagChips();
  }
  fill(tagsBody, h("div", { class: "card-b", id: "tags-form" }, chipsEl,
    h("div", { class: "fields", style: { marginTop: "10px" } },
      h("div", { class: "field" }, h("label", { for: "run-label" }, "Label"), labelIn),
      h("div", { class: "field" }, h("label", { for: "run-tags" }, "Tags"), tagsIn,
        h("span", { class: "hint", id: "run-tags-hint" }, "separated by spaces or commas; letters, digits and _ . : - (at most 32 each, 16 tags)"))),
    h("div", { class: "row", style: { marginTop: "10px" } }, saveBtn, tagsMsg)));
  saveBtn.addEventListener("click", async () => {
    for (const el of tagsBody.querySelectorAll(".invalid")) el.classList.remove("invalid");
    for (const el of tagsBody.querySelectorAll(".field-error")) el.remove();
    fill(tagsMsg);
    const tags = tagsIn.value.split(/[\s,]+/).filter(Boolean);
    saveBtn.disabled = true;
    try {
      run = await api.editRun(id, { tags, label: labelIn.value.trim() });
      forgetRun(id);
      paintHead();
      paintTagForm();
      fill(tagsMsg, h("span", { class: "small muted" }, "Saved."));
      announce(`Run ${id}: label and tags saved`);
    } catch (e) {
      const el = e.field && e.field.startsWith("tags") ? tagsIn : e.field === "label" ? labelIn : null;
      if (el) {
        el.classList.add("invalid");
        el.setAttribute("aria-invalid", "true");
        el.closest(".field").append(h("div", { class: "field-error" }, e.detail));
        el.focus();
      }
      fill(tagsMsg, h("span", { class: "field-error", role: "alert" }, e.detail));
    } finally {
      saveBtn.disabled = false;
    }
  });
  tagsIn.addEventListener("input", () => tagsIn.removeAttribute("aria-invalid"));

  let evalMsg = null;
  const stop = poll(async () => {
    let fresh;
    try {
      fresh = await api.run(id);
    } catch (e) {
      if (e.status === 404) {
        fill(root, emptyState(`Run #${id} not found`, "It may have been deleted.",
          h("div", { style: { marginTop: "10px" } }, h("a", { class: "btn", href: "#/runs" }, "All runs"))));
        return false;
      }
      throw e;
    }
    const first = !run;
    if (!first && fresh.status !== run.status) announce(`Run ${id} ${fresh.status}`);
    run = fresh;
    if (first) {
      paintConfig();
      paintTagForm();
      evalMsg = paintEvalForm();
      stopCurve = liveCurve(chart, id, {
        onUpdate: (c) => {
          progress.textContent = ACTIVE.has(c.status) ? `${c.episodes_done}/${c.episodes_total} episodes` : `${c.episodes_total} episodes`;
        },
      });
    }
    paintHead();
    paintStats();
    paintTagChips();
    await paintEvaluation();
    if (pendingEval) {
      const job = await api.job(pendingEval);
      if (!ACTIVE.has(job.status)) {
        fill(evalMsg, h("span", { class: "small muted" }, `job #${job.id} ${job.status}${job.error ? `: ${job.error}` : ""}`));
        announce(`Evaluation job ${job.id} ${job.status}`);
        pendingEval = null;
        evalShownFor = null;
        run = await api.run(id);
        paintStats();
        await paintEvaluation();
      } else {
        fill(evalMsg, h("span", { class: "small muted" }, `job #${job.id} ${job.status} · ${pct(job.progress)}`));
      }
    }
    return true;
  }, () => (run && (ACTIVE.has(run.status) || pendingEval) ? 1500 : 6000));

  return () => {
    stop();
    if (stopCurve) stopCurve();
  };
}
