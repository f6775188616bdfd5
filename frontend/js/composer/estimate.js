// The Launch box's "Before training": what the composed team could reach before a minute is spent training it, as the
// team is edited. POST /api/potential (the composed train body, ESTIMATE_TRIALS trials) gives the team's potential
// (knows the state), the planner's score (knows the model, decides from its own belief) and random on the same
// trials; every number is the server's. A team beyond what a request computes gets a 422 carrying `as_job`: the
// box then offers a button that runs the same body as a `potential` job and shows its result when it is done.
import { api, poll } from "../api.js";
import { csvButton } from "../csv.js";
import { fill, h, icon } from "../dom.js";
import { HEURISTIC, isHeuristic, PLANNER_HELP, POTENTIAL_HELP } from "../evaluation.js";
import { ci, num, pct } from "../format.js";
import { ACTIVE, progressLine } from "../jobpage.js";

export const ESTIMATE_TRIALS = 300;
const WAIT_MS = 500; // after the last edit

/** The POST /api/potential body of the composed team: the scenario and team of its train body (so an edit of
 *  the training settings asks nothing again), ESTIMATE_TRIALS trials. */
export function estimateBody(train) {
  const body = { config: { scenario: train.config.scenario, team: train.config.team }, evaluation: { trials: ESTIMATE_TRIALS } };
  if (train.preset) body.preset = train.preset;
  return body;
}

export function estimateBox(ctx, bodyOf) {
  const box = h("div", { class: "estimate", id: "launch-estimate", "aria-live": "polite", "aria-busy": "false" });
  const el = h("section", { class: "estimate-wrap", "aria-labelledby": "estimate-title" },
    h("h3", { id: "estimate-title" }, "Before training"), box);
  let sig = null;
  let timer = null;
  let seq = 0;
  let ctrl = null;
  let stopJob = null;

  function rows(res) {
    const out = [["potential", isHeuristic(res) ? `potential, ${HEURISTIC}` : "potential", res.simulated,
      isHeuristic(res) ? "a look-ahead on the true state" : POTENTIAL_HELP]];
    if (res.planner) out.push(["planner", "planner", res.planner, PLANNER_HELP]);
    out.push(["random", "random", res.random, "each agent at a random house"]);
    return out;
  }

  function paint(res, how) {
    const list = rows(res);
    const csv = csvButton(() => ({
      name: `htlab-estimate-${res.team || "team"}.csv`,
      columns: ["policy", "trials", "mean", "ci95_low", "ci95_high", "failure_rate", "potential_fraction", "planner_fraction",
        "method", "value"],
      rows: list.map(([k, , s]) => ({ policy: k, trials: s.trials, mean: s.mean, ci95_low: s.ci95[0], ci95_high: s.ci95[1],
        failure_rate: s.failure_rate, potential_fraction: s.potential_fraction, planner_fraction: s.planner_fraction,
        method: k === "potential" ? res.method : null, value: k === "potential" ? res.value : null })),
    }), "CSV", "Download the estimate as CSV");
    const p = res.planner;
    fill(box,
      h("table", { class: "data compact", id: "estimate-table" },
        h("caption", { class: "sr-only" }, `What the team could reach, ${res.trials} trials, before training`),
        h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Policy"), h("th", { scope: "col", class: "num" }, "Score"),
          h("th", { scope: "col", class: "num" }, "95% CI"))),
        h("tbody", {}, list.map(([k, name, s, help]) => h("tr", { dataset: { policy: k } },
          h("th", { scope: "row" }, name, h("div", { class: "small faint" }, help)),
          h("td", { class: "num" }, num(s.mean, 2)), h("td", { class: "num small muted" }, ci(s.ci95)))))),
      p && p.potential_fraction !== null && p.potential_fraction !== undefined
        ? h("p", { class: "small", id: "estimate-share" }, `The planner goes ${pct(p.potential_fraction)} of the way from random to the potential.`)
        : null,
      h("div", { class: "row between small muted" },
        h("span", {}, `${res.trials} trials${how ? ` · ${how}` : ""}${res.method === "exact" ? `, exact potential ${num(res.value, 3)}` : ""}`), csv));
  }

  function busy(on, text) {
    box.setAttribute("aria-busy", on ? "true" : "false");
    if (text) fill(box, h("p", { class: "small muted" }, text));
  }

  function beyond(e, body) {
    const btn = h("button", { type: "button", class: "btn sm", id: "estimate-job" }, icon("play"),
      `Estimate as a job (${ESTIMATE_TRIALS} trials)`);
    btn.addEventListener("click", () => runJob(body, btn));
    // the server's line without its field and its API instructions: the button is the way to run it
    const why = e.detail.replace(/^[\w.[\]]+: /, "").replace(/; run it as a job:.*$/, "");
    fill(box, h("p", { class: "small", id: "estimate-bound", title: e.detail }, `Not estimated as you edit: ${why}.`), btn);
  }

  async function runJob(body, btn) {
    btn.disabled = true;
    let job;
    try {
      job = await api.submit({ kind: "potential", ...body });
    } catch (e) {
      btn.disabled = false;
      box.append(h("p", { class: "notice err" }, `Not launched: ${e.detail || e.message}`));
      return;
    }
    const mine = sig;
    const line = h("p", { class: "small muted", id: "estimate-job-status" }, `Job #${job.id} queued…`);
    fill(box, line);
    if (stopJob) stopJob();
    stopJob = poll(async () => {
      if (sig !== mine) return false; // the team changed: this job's answer is not this team's
      let j;
      try {
        j = await api.job(job.id);
      } catch (e) {
        line.textContent = `Job #${job.id}: could not be read (${e.detail || e.message}); trying again…`;
        return true;
      }
      if (ACTIVE.has(j.status)) {
        line.textContent = `Job #${job.id}: ${progressLine(j)}`;
        return true;
      }
      if (j.status === "succeeded") paint(j.result, `job #${j.id}`);
      else fill(box, h("p", { class: "notice err" }, `Job #${j.id} ${j.status}${j.error ? `: ${j.error}` : ""}`));
      return false;
    }, 1500);
  }

  async function estimate() {
    const body = bodyOf();
    const mine = ++seq;
    if (ctrl) ctrl.abort();
    ctrl = new AbortController();
    busy(true, "Estimating the potential and the planner…");
    try {
      const res = await api.potential(body, { signal: ctrl.signal });
      if (mine !== seq) return;
      paint(res, null);
    } catch (e) {
      if (mine !== seq || e.name === "AbortError") return;
      if (e.status === 422 && e.asJob) beyond(e, body);
      else fill(box, h("p", { class: "small muted", id: "estimate-error" }, `No estimate: ${e.detail || e.message}`));
    } finally {
      if (mine === seq) busy(false);
    }
  }

  /** The team or scenario may have changed: estimate again if the body did, WAIT_MS after the last edit. */
  function changed() {
    if (!ctx.state) return;
    const s = JSON.stringify(bodyOf());
    if (s === sig) return;
    sig = s;
    if (stopJob) stopJob();
    stopJob = null;
    clearTimeout(timer);
    busy(true, "Estimating the potential and the planner…");
    timer = setTimeout(estimate, WAIT_MS);
  }

  return { el, changed, stop: () => { clearTimeout(timer); if (ctrl) ctrl.abort(); if (stopJob) stopJob(); } };
}
