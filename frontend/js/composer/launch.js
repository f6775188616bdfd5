// The launch card: the plan of what Train will submit, and the submission itself: one train job per seed,
// the server's 422 shown at the field it names.
import { api } from "../api.js";
import { card, fill, h, icon, toast } from "../dom.js";
import { go } from "../state/url.js";
import { estimateBody, estimateBox } from "./estimate.js";
import { CAPS, teamStats } from "./state.js";
import { markVaried, sweepSize, varyBody } from "./vary.js";

// A sweep's time estimate: training episodes over a measured throughput, plus the evaluations. Measured on the
// 2-core development machine (shared, nice'd), fig4-nh1 (3 agents, 3 houses, horizon 30), the paper learner,
// one torch thread: 8 runs stacked trained 1600 episodes in 12.4 s wall (129 episodes/s; a single run 34/s);
// 12 runs x 400 episodes took 23.1 s of CPU (208 episodes/s) but 90 s wall under a load of 13 on 2 cores.
// Evaluating a run beside its baselines and the optimum took ~2 ms per trial. 120 episodes/s is the stacked
// rate of a quiet machine, rounded down; a busy one is slower. Episodes cost in proportion to the horizon
// and the agents, and by the learner's cost per episode relative to the paper learner's (GET /api/presets'
// learners[].cost, measured by `htlab bench`); a worker trains one sweep at a time, so more workers do not
// shorten one sweep.
export const EPISODES_PER_SECOND = 120; // stacked, 3 agents, horizon 30, the paper learner
export const EVAL_SECONDS_PER_TRIAL = 0.002; // per run: the team, random, stay, worst and the optimum

/** Seconds a sweep of `runs` runs should take on that machine (a rough guide, not a promise). */
export function sweepSeconds(runs, { episodes, trials, horizon, agents, cost }) {
  const scale = (Math.max(1, horizon || 30) / 30) * (Math.max(1, agents || 3) / 3) * (cost > 0 ? cost : 1);
  return (runs * episodes * scale) / EPISODES_PER_SECOND + runs * (trials || 0) * EVAL_SECONDS_PER_TRIAL;
}

function aboutText(sec) {
  if (!Number.isFinite(sec)) return "—";
  if (sec < 90) return `about ${Math.max(5, Math.round(sec / 5) * 5)} s`;
  if (sec < 5400) return `about ${Math.round(sec / 60)} min`;
  return `about ${(sec / 3600).toFixed(1)} h`;
}

/** The POST /api/jobs body of a sweep: the composed team and scenario, the varied fields, seeds x points. */
export function sweepBody(state) {
  const tr = state.training;
  const one = jobBody(state, Number.isInteger(tr.seed) ? tr.seed : 0);
  const b = { kind: "sweep", config: { scenario: one.config.scenario, team: one.config.team, reward: tr.reward,
    ...(one.config.learner ? { learner: one.config.learner } : {}) },
    vary: varyBody(state), seeds: tr.seeds, seed: one.config.seed, episodes: tr.episodes, trials: tr.trials };
  if (one.preset) b.preset = one.preset;
  const lab = String(tr.label || "").trim();
  if (lab) b.name = lab;
  return b;
}

/** The "Seeds" line of the plan: how many seeds, and which. */
export function seedsText(seeds, first) {
  const n = Number.isInteger(seeds) ? seeds : 1;
  const s0 = Number.isInteger(first) ? first : 0;
  return n > 1 ? `${n}: seeds ${s0}–${s0 + n - 1} (${n} jobs)` : `1: seed ${s0}`;
}

function agentBody(a) {
  const out = { name: a.name ?? "" };
  for (const k of [...CAPS, "b_th", "u", "w"]) out[k] = a[k];
  out.theta = a.theta === null || a.theta === undefined ? null : a.theta;
  return out;
}

/** The POST /api/jobs body of one seed. */
export function jobBody(state, seedValue) {
  const tr = state.training;
  const sc = { ...state.scenario };
  if (state.modified && sc.name && !String(sc.name).endsWith("*")) sc.name = `${String(sc.name).slice(0, 62)}*`;
  const b = {
    kind: "train",
    config: {
      scenario: sc,
      team: { agents: state.agents.map(agentBody), name: state.teamName || "" },
      episodes: tr.episodes, seed: seedValue, reward: tr.reward,
    },
  };
  if (tr.learner) b.config.learner = { algorithm: tr.learner }; // a named learner's fields, by its name
  if (state.preset && !state.modified) b.preset = state.preset;
  const lab = String(tr.label || "").trim();
  if (lab) b.label = lab;
  else if (!state.preset || state.modified) b.label = state.teamName ? String(state.teamName).slice(0, 64) : "custom";
  if (tr.evaluate) b.evaluation = { trials: tr.trials };
  return b;
}

/** The learner a job of this state trains with: the chosen one, else the server's default. */
function learnerName(ctx, tr) {
  if (tr.learner) return tr.learner;
  const def = ((ctx.presets && ctx.presets.learners) || []).find((l) => l.default);
  return def ? def.name : "default";
}

/** That learner's CPU per episode relative to the paper learner's (1 when the server does not say). */
function learnerCost(ctx, tr) {
  const name = learnerName(ctx, tr);
  const known = ((ctx.presets && ctx.presets.learners) || []).find((l) => l.name === name);
  return known && known.cost > 0 ? known.cost : 1;
}

export function launchCard(ctx) {
  const topTrain = h("button", { type: "button", class: "btn primary", id: "launch-train-top" }, icon("play"), "Train");
  const launchBtn = h("button", { type: "button", class: "btn primary", id: "launch-train" }, icon("play"), "Train");
  const launchMsg = h("div", { id: "launch-error", role: "alert" });
  const modelLink = h("a", { href: "#/model", class: "small" }, "Model tables of this scenario");
  const plan = h("dl", { class: "kv plan", id: "launch-plan" });
  ctx.launchMsg = launchMsg;
  // what the team could reach before training: the first seed's body, without training fields
  const estimate = estimateBox(ctx, () => estimateBody(jobBody(ctx.state, 0)));
  const el = card("Launch", {
    id: "launch-card",
    body: h("div", { class: "card-b launch-box" }, plan, estimate.el, launchBtn, launchMsg,
      h("div", { class: "row between small" }, h("a", { href: "#/jobs", class: "small" }, "Jobs"), modelLink)),
  });

  function paintPlan() {
    const state = ctx.state;
    if (!state) return;
    const tr = state.training;
    const sc = state.scenario;
    const st = teamStats(state.agents);
    markVaried(ctx);
    fill(plan,
      h("dt", {}, "Team"), h("dd", {}, `${st.n} agents, ${st.homogeneous ? "homogeneous" : "heterogeneous"}`
        + `${state.preset ? ` (${state.preset}${state.modified ? ", modified" : ""})` : ""}`),
      h("dt", {}, "Scenario"), h("dd", {}, `${sc.houses} houses${sc.auxiliary ? ` + ${sc.auxiliary} aux` : ""}, horizon ${sc.horizon}`
        + `${sc.initial === "heavy" ? ", heavy" : ""}${sc.sudden_event ? `, event @${sc.sudden_event}` : ""}`),
      h("dt", {}, "Training"), h("dd", {}, `${tr.episodes} episodes, ${tr.reward} reward, ${learnerName(ctx, tr)} learner`),
      h("dt", {}, "Seeds"), h("dd", {}, sweepSize(state) ? `${seedsText(tr.seeds, tr.seed).replace(/ \(\d+ jobs\)$/, "")} per point`
        : seedsText(tr.seeds, tr.seed)),
      h("dt", {}, "Evaluation"), h("dd", {}, tr.evaluate || sweepSize(state) ? `${tr.trials} trials after training` : "none"),
      ...sweepPlan(state));
    estimate.changed();
  }

  /** The plan's sweep lines: points x seeds = runs, and the estimated time (see sweepSeconds). */
  function sweepPlan(state) {
    const size = sweepSize(state);
    if (!size) return [];
    const tr = state.training;
    const seeds = Number.isInteger(tr.seeds) ? tr.seeds : 1;
    const runs = size.points * seeds;
    const cost = learnerCost(ctx, tr);
    const sec = sweepSeconds(runs, { episodes: Number(tr.episodes) || 0, trials: Number(tr.trials) || 0,
      horizon: Number(state.scenario.horizon), agents: state.agents.length, cost });
    return [h("dt", {}, "Sweep"), h("dd", { id: "sweep-runs" }, `${size.points} point${size.points === 1 ? "" : "s"} × ${seeds} seed${seeds === 1 ? "" : "s"}`
      + ` = ${runs} run${runs === 1 ? "" : "s"}, one job`),
    h("dt", {}, "Estimated time"), h("dd", { id: "sweep-eta", title: `${runs} runs × ${tr.episodes} episodes at about ${EPISODES_PER_SECOND} `
      + `episodes/s (measured, horizon 30, 3 agents, the paper learner; ${learnerName(ctx, tr)} costs ${cost}x), plus ${EVAL_SECONDS_PER_TRIAL * 1000} ms per evaluation trial per run` },
    aboutText(sec))];
  }

  function paintButtons() {
    const n = ctx.state.training.seeds;
    const size = sweepSize(ctx.state);
    const runs = size ? size.points * (Number.isInteger(n) ? n : 1) : 0;
    for (const b of [launchBtn, topTrain]) {
      b.lastChild.textContent = size ? `Launch sweep (${runs} runs)` : Number.isInteger(n) && n > 1 ? `Train ${n} seeds` : "Train";
    }
    paintPlan();
  }

  function paintModelLink() {
    const p = ctx.presets;
    const s = ctx.state;
    const mp = p && (p.teams.find((t) => t.name === s.preset) || p.teams.find((t) => t.scenario === s.scenarioBase));
    modelLink.href = mp ? `#/model?preset=${encodeURIComponent(mp.name)}` : "#/model";
  }

  function busy(on) {
    launchBtn.disabled = on;
    topTrain.disabled = on;
  }

  async function launchSweep() {
    busy(true);
    try {
      const job = await api.submit(sweepBody(ctx.state));
      toast(`Queued sweep job #${job.id} (${job.run_ids.length} runs)`, "ok");
      go("sweep", job.id);
    } catch (e) {
      // a value's error names vary[i].values[j]: shown at the row's values input
      const f = e.field && !ctx.errors.fieldElement(e.field) ? e.field.replace(/\[\d+\]$/, "") : e.field;
      const placed = ctx.errors.show(f, e.detail || e.message);
      fill(launchMsg, h("div", { class: "notice err" }, "Not launched: ", e.detail || e.message));
      const target = ctx.errors.fieldElement(f);
      if (placed && target && target.focus) target.focus();
      else launchMsg.scrollIntoView({ block: "nearest" });
    } finally {
      busy(false);
    }
  }

  async function launch() {
    ctx.errors.clearAll();
    if (sweepSize(ctx.state)) {
      launchSweep();
      return;
    }
    const tr = ctx.state.training;
    const n = tr.seeds;
    const [lo, hi] = ctx.bounds.seeds;
    if (!Number.isInteger(n) || n < lo || n > hi) {
      ctx.errors.show("seeds", `seeds: must be an integer in ${lo}..${hi}, got ${JSON.stringify(n)}`);
      ctx.fields.seeds.focus();
      return;
    }
    const first = Number.isInteger(tr.seed) ? tr.seed : 0;
    busy(true);
    const jobs = [];
    try {
      for (let k = 0; k < n; k++) {
        jobs.push(await api.submit(jobBody(ctx.state, Number.isInteger(tr.seed) ? first + k : tr.seed)));
      }
    } catch (e) {
      const placed = ctx.errors.show(e.field, e.detail || e.message);
      fill(launchMsg, h("div", { class: "notice err" },
        jobs.length ? `${jobs.length} job(s) queued, then: ` : "Not launched: ", e.detail || e.message));
      const target = ctx.errors.fieldElement(e.field);
      if (placed && target && target.focus) target.focus();
      else launchMsg.scrollIntoView({ block: "nearest" });
      busy(false);
      if (!jobs.length) return;
    }
    busy(false);
    toast(jobs.length === 1 ? `Queued job #${jobs[0].id} (run #${jobs[0].run_id})` : `Queued ${jobs.length} jobs`, "ok");
    go("jobs", null, { job: jobs[0].id });
  }
  launchBtn.addEventListener("click", launch);
  topTrain.addEventListener("click", launch);

  return { el, topTrain, paintPlan, paintButtons, paintModelLink, stop: estimate.stop };
}
