// The Replay view (#/replay/<run>?trial=N&policy=P&t=K): one evaluation trial of a run played step by step,
// from GET /api/runs/{id}/episode. The URL holds the trial, the policy and the step, so a copied link reopens
// the same picture. Every policy replays the same trial (same initial state and draws), so switching policy
// keeps the step. The live region speaks the step when the user steps or pauses, never on a playing tick.
import { ApiError, api, runDetail } from "./api.js";
import { announce, card, emptyState, fill, h, nextId } from "./dom.js";
import { knowsText } from "./evaluation.js";
import { num } from "./format.js";
import { paintAll, stepSentence } from "./replay/paint.js";
import { scenarioText, teamText } from "./runs.js";
import { replaceParams } from "./state/url.js";

export const POLICIES = ["team", "random", "stay", "worst", "optimum", "planner"];
const SPEEDS = [1, 2, 4, 8];
const GLYPHS = { back: '<path d="M15 6l-6 6 6 6"/>', forward: '<path d="M9 6l6 6-6 6"/>',
  play: '<path d="M7 5l12 7-12 7z"/>', pause: '<path d="M8 5v14M16 5v14"/>' };

/** The transport's icons (dom.js has no step or pause icon), inline like dom.js icon(). */
function glyph(name) {
  const span = h("span", { class: "ic", "aria-hidden": "true", style: { display: "inline-flex" } });
  span.innerHTML = `<svg viewBox="0 0 24 24" fill="none" stroke="currentColor" stroke-width="2" stroke-linecap="round"
    stroke-linejoin="round">${GLYPHS[name]}</svg>`;
  return span;
}

function intParam(v, fallback) {
  const n = Number(v);
  return v !== undefined && v !== "" && Number.isInteger(n) && n >= 0 ? n : fallback;
}

/** The evaluation's score of `trial` under each policy ({policy: row}), for the "in the evaluation" line; `ev`
 *  holds that trial's rows only (GET /api/runs/{id}/evaluation?trial=N). */
function trialRows(ev, trial) {
  const out = {};
  const find = (rows) => (rows || []).find((r) => r.trial === trial);
  out.team = find(ev.trials);
  for (const [k, rows] of Object.entries(ev.baseline_trials || {})) out[k] = find(rows);
  return out;
}

export function mount(root, { arg, params }) {
  const id = Number(arg);
  if (!Number.isInteger(id) || id < 1) {
    root.append(emptyState("No such run", "Open a replay from a run's evaluation."));
    return null;
  }
  const evalId = intParam(params.eval_id, null);
  const st = {
    trial: intParam(params.trial, 0), policy: POLICIES.includes(params.policy) ? params.policy : "team",
    t: intParam(params.t, 0), ep: null, timer: null, trials: null, ev: null, agents: null, seq: 0,
  };
  const cache = new Map();

  const title = h("h1", {}, `Replay · run #${id}`);
  const subtitle = h("p", { id: "rp-sub" });
  const back = h("a", { class: "btn", href: `#/run/${id}`, id: "rp-back" }, `← Run #${id}`);
  root.append(h("div", { class: "page-head" }, h("div", {}, title, subtitle), h("div", { class: "actions" }, back)));

  // controls: policy, trial, speed; the transport; the scrubber
  const policyName = nextId("pol");
  const policyBox = h("fieldset", { class: "field rp-policy", id: "rp-policy" }, h("legend", { class: "label" }, "Policy"),
    // what a policy decides from, where the switch shows it (the episode's `knows` says the same)
    h("div", { class: "seg" }, POLICIES.map((p) => h("label", knowsText(p) ? { title: `${p}: ${knowsText(p)}` } : {},
      h("input", { type: "radio", name: policyName, value: p, checked: p === st.policy }), p))));
  const trialIn = h("input", { type: "number", id: "rp-trial", min: 0, step: 1, value: String(st.trial), dataset: { field: "trial" } });
  const trialErr = h("div", { class: "field-error", id: "rp-trial-error", role: "alert" });
  const speed = h("select", { id: "rp-speed" }, SPEEDS.map((s) => h("option", { value: s, selected: s === 2 }, `${s} steps/s`)));
  const trialLabel = h("label", { for: "rp-trial" }, "Trial");
  const field = (label, el, extra) => h("div", { class: "field" }, typeof label === "string" ? h("label", { for: el.id }, label) : label,
    el, extra || null);
  const btn = (id_, label, ic, keys, onclick) => h("button", { type: "button", class: "btn", id: id_, "aria-label": label,
    title: `${label} (${keys})`, "aria-keyshortcuts": keys, onclick }, glyph(ic), h("span", { class: "rp-btn-text" }, label));
  const backBtn = btn("rp-back-step", "Step back", "back", "ArrowLeft", () => stepBy(-1));
  const fwdBtn = btn("rp-fwd-step", "Step forward", "forward", "ArrowRight", () => stepBy(1));
  const playBtn = h("button", { type: "button", class: "btn primary", id: "rp-play", "aria-keyshortcuts": "Space", onclick: () => toggle() });
  const scrub = h("input", { type: "range", id: "rp-scrub", min: 0, max: 0, step: 1, value: "0" });
  const scrubOut = h("output", { for: "rp-scrub", id: "rp-t" }, "");
  const evalLine = h("p", { class: "small muted rp-evalline", id: "rp-evalline" });
  const controls = card("Play", {
    id: "rp-controls", sub: "Space play / pause · ← → step · Home / End first / last step",
    body: h("div", {},
      h("div", { class: "controls" }, policyBox, field(trialLabel, trialIn, trialErr), field("Speed", speed)),
      h("div", { class: "controls rp-transport" }, backBtn, playBtn, fwdBtn,
        h("div", { class: "field rp-scrub" }, h("label", { for: "rp-scrub" }, "Step"), h("div", { class: "slider" }, scrub, scrubOut))),
      h("div", { class: "card-b", style: { paddingTop: 0 } }, evalLine)),
  });
  const boxes = { stats: h("div", { class: "stat-row", id: "rp-stats" }), stage: h("div", { class: "card-b" }),
    table: h("div", {}), agents: h("div", { class: "grid three rp-agents-grid", id: "rp-agents" }) };
  const msg = h("div", { id: "rp-msg" });
  const stepCard = card("The houses", { id: "rp-step-card", sub: "true fire and rescue levels, agents at their house",
    body: [boxes.stats, boxes.stage, h("h3", { class: "table-title" }, "The step in numbers"), boxes.table] });
  const agentsCard = h("section", { "aria-labelledby": "rp-agents-title", class: "stack" },
    h("h2", { id: "rp-agents-title", class: "rp-section-h" }, "The agents: what each saw, heard and believes ",
      h("span", { class: "small muted" }, "(belief in % per level; outlined: the true level)")), boxes.agents);
  const body = h("div", { class: "stack", hidden: true }, stepCard, agentsCard);
  root.append(h("div", { class: "stack" }, controls, msg, body));

  function paintPlay() {
    const playing = st.timer !== null;
    fill(playBtn, glyph(playing ? "pause" : "play"), playing ? "Pause" : "Play");
    playBtn.setAttribute("aria-label", playing ? "Pause" : "Play");
  }

  function paint() {
    const ep = st.ep;
    if (!ep) return;
    st.t = Math.max(0, Math.min(ep.horizon, st.t));
    scrub.max = String(ep.horizon);
    scrub.value = String(st.t);
    scrub.setAttribute("aria-valuetext", `step ${st.t} of ${ep.horizon}`);
    scrubOut.textContent = `t = ${st.t} / ${ep.horizon}`;
    backBtn.disabled = st.t === 0;
    fwdBtn.disabled = st.t === ep.horizon;
    paintAll(boxes, ep, st.t, st.agents);
    root.dataset.t = String(st.t);
    replaceParams({ trial: st.trial, policy: st.policy, t: st.t, eval_id: evalId });
  }

  let sayTimer = null;
  function say(prefix = "") { // debounced: a scrub drag speaks where it stops
    clearTimeout(sayTimer);
    sayTimer = setTimeout(() => { if (st.ep) announce(`${prefix}${stepSentence(st.ep, st.t)}`); }, 250);
  }

  function goTo(t, { speak = true } = {}) {
    if (!st.ep) return;
    st.t = Math.max(0, Math.min(st.ep.horizon, t));
    paint();
    if (speak && st.timer === null) say();
  }
  function stepBy(d) {
    pause(false);
    goTo(st.t + d);
  }
  function play() {
    if (!st.ep || st.timer !== null) return;
    if (st.t >= st.ep.horizon) goTo(0, { speak: false });
    st.timer = setInterval(() => {
      if (st.t >= st.ep.horizon) pause();
      else goTo(st.t + 1, { speak: false });
    }, 1000 / Number(speed.value));
    paintPlay();
    announce("Playing");
  }
  function pause(speak = true) {
    if (st.timer === null) return;
    clearInterval(st.timer);
    st.timer = null;
    paintPlay();
    if (speak) say("Paused. ");
  }
  function toggle() {
    if (st.timer === null) play();
    else pause();
  }

  function paintHead(ep) {
    fill(title, `Replay · run #${id} · trial ${ep.trial}`);
    const run = st.run;
    const outcome = ep.failed ? "failed" : `complete at step ${ep.completion_step}`;
    subtitle.textContent = `${run ? `${teamText(run.config)} — ${scenarioText(run.config)} — ` : ""}`
      + `${ep.policy}${ep.knows ? ` (${ep.knows})` : ""} scores ${num(ep.score, 3)} over ${ep.horizon} steps, ${outcome}`;
  }

  // the line's rows are one trial's: fetched with the evaluation's protocol first, then per trial chosen
  async function loadEvalLine() {
    const want = st.trial;
    if (!st.ev || trialRows(st.ev, want).team) return;
    let ev;
    try {
      ev = await api.evaluationTrial(id, want, evalId);
    } catch (e) {
      if (want === st.trial) evalLine.textContent = `Trial ${want}'s scores in the evaluation could not be loaded: ${e.detail || e.message}`;
      return;
    }
    if (want !== st.trial) return; // the user moved on: that trial's own request paints its line
    st.ev = ev;
    paintEvalLine();
  }

  function paintEvalLine() {
    if (!st.ev) return;
    const rows = trialRows(st.ev, st.trial);
    const bits = POLICIES.filter((p) => rows[p]).map((p) => `${p} ${num(rows[p].score, 3)}${rows[p].failed ? " (failed)" : ""}`);
    evalLine.textContent = bits.length ? `Trial ${st.trial} in the evaluation (#${st.ev.eval_id}): ${bits.join(" · ")}` : "";
  }

  async function load({ speak = false } = {}) {
    const key = `${st.trial}/${st.policy}`;
    const seq = ++st.seq;
    fill(msg);
    if (!cache.has(key)) {
      cache.set(key, api.episode(id, { trial: st.trial, policy: st.policy, evalId }).catch((e) => {
        cache.delete(key);
        throw e;
      }));
    }
    let ep;
    try {
      ep = await cache.get(key);
    } catch (e) {
      if (seq !== st.seq) return;
      if (e instanceof ApiError && e.field === "trial") showTrialError(e.detail.replace(/^trial: /, ""));
      body.hidden = true; // not the last episode's picture under this trial and policy
      st.ep = null;
      fill(msg, h("p", { class: "notice err", role: "alert" }, e.message));
      return;
    }
    if (seq !== st.seq) return;
    st.ep = ep;
    body.hidden = false;
    paintHead(ep);
    paintEvalLine();
    loadEvalLine();
    paint();
    if (speak) say();
  }

  function showTrialError(text) {
    trialErr.textContent = text;
    trialIn.classList.toggle("invalid", Boolean(text));
    if (text) trialIn.setAttribute("aria-invalid", "true");
    else trialIn.removeAttribute("aria-invalid");
  }

  policyBox.addEventListener("change", (e) => {
    st.policy = e.target.value;
    pause(false);
    load({ speak: true });
  });
  trialIn.addEventListener("change", () => {
    const n = Number(trialIn.value);
    const max = st.trials === null ? Infinity : st.trials - 1;
    if (trialIn.value.trim() === "" || !Number.isInteger(n) || n < 0 || n > max) {
      showTrialError(`must be an integer in 0..${max}`);
      return;
    }
    showTrialError("");
    pause(false);
    st.trial = n;
    st.t = 0;
    load({ speak: true });
  });
  speed.addEventListener("change", () => {
    if (st.timer !== null) {
      pause(false);
      play();
    }
  });
  scrub.addEventListener("input", () => {
    pause(false);
    goTo(Number(scrub.value));
  });

  // Space, the arrows, Home and End anywhere in the view, except where a control wants them itself
  function onKey(e) {
    if (e.altKey || e.ctrlKey || e.metaKey || !st.ep || !root.isConnected) return;
    const el = e.target;
    const tag = el && el.tagName;
    if (tag === "INPUT" || tag === "SELECT" || tag === "TEXTAREA" || (el.closest && el.closest(".modebar"))) return;
    if ((tag === "BUTTON" || tag === "A") && (e.key === " " || e.key === "Enter")) return;
    const acts = { " ": toggle, ArrowLeft: () => stepBy(-1), ArrowRight: () => stepBy(1),
      Home: () => { pause(false); goTo(0); }, End: () => { pause(false); goTo(st.ep.horizon); } };
    const act = acts[e.key];
    if (!act) return;
    e.preventDefault();
    act();
  }
  document.addEventListener("keydown", onKey);
  const onTheme = () => paint(); // the belief cells' colours come from the theme
  document.addEventListener("themechange", onTheme);

  paintPlay();
  (async () => {
    try {
      // one trial's rows, not every trial's: the count is the protocol's
      const [run, ev] = await Promise.all([runDetail(id), api.evaluationTrial(id, st.trial, evalId)]);
      st.run = run;
      st.agents = run.config.team.agents;
      st.ev = ev;
      st.trials = ev.protocol.trials;
      trialIn.max = String(st.trials - 1);
      fill(trialLabel, `Trial (0–${st.trials - 1})`);
    } catch (e) {
      if (!root.isConnected) return;
      controls.hidden = true; // nothing to play
      fill(msg, e.status === 404 && e.field !== "eval_id"
        ? emptyState(`Run #${id} not found`, "It may have been deleted.")
        : h("p", { class: "notice err", role: "alert" }, e.message));
      return;
    }
    if (!root.isConnected) return;
    if (st.trial > st.trials - 1) { // a link to a trial this evaluation does not have
      showTrialError(`must be an integer in 0..${st.trials - 1}`);
      return;
    }
    await load();
  })();

  return () => {
    clearInterval(st.timer);
    clearTimeout(sayTimer);
    st.timer = null;
    document.removeEventListener("keydown", onKey);
    document.removeEventListener("themechange", onTheme);
  };
}
