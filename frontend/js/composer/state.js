// The composer's state (team, scenario, training settings), kept in localStorage; the bounds of every field,
// read from the `limits` GET /api/presets serves; and the team statistics the table and the plan show.

export const KEY = "htlab.composer.v1";
export const CAPS = ["fire", "rescue", "sensing", "comm"];
export const CAP_LABEL = { fire: "Fire", rescue: "Rescue", sensing: "Sensing", comm: "Comm" };
export const CAP_COLOR = { fire: "#e4572e", rescue: "#3b6fd8", sensing: "#17a398", comm: "#9b5de5" }; // as .cap.* in app.css
export const NOISY_THETA = 5;
// learner "": the server's default learner (GET /api/presets), else a named learner's name
export const DEFAULT_TRAINING = { episodes: 500, seeds: 1, seed: 0, reward: "belief", learner: "", evaluate: true, trials: 500, label: "" };

// Used only until /api/presets answers; the inputs are drawn again with the served limits then.
const FALLBACK = { episodes: [1, 100000], trials: [1, 100000], capability: [0, 5], agents: [1, 16], houses: [1, 32],
  auxiliary: [0, 31], horizon: [1, 500], seeds: [1, 10], sweep_values: [1, 16], sweep_fields: [1, 2] };
const FALLBACK_FIELDS = { theta: [0, 1e6], b_th: [0, 1], u: [0, 100], w: [0, 1], discount: [0, 1], step: [1, 500], name: 64 };

/** Every bound of the composer's inputs from the served `limits` (its [lo, hi] pairs, and the per-field
 *  `bounds` table for the agents' and the scenario's numbers); the core's cross-field rules narrow them
 *  (auxiliary houses < houses, a sudden event or deadline within the horizon). */
export function boundsFrom(limits) {
  const pair = (k) => {
    const v = limits && limits[k];
    return Array.isArray(v) && v.length === 2 && v.every(Number.isFinite) ? v : FALLBACK[k];
  };
  const table = (limits && limits.bounds) || {};
  const range = (group, k, fb) => {
    const f = table[group] && table[group][k];
    return f && Number.isFinite(f.lo) && Number.isFinite(f.hi) ? [f.lo, f.hi] : fb;
  };
  const b = {};
  for (const k of Object.keys(FALLBACK)) b[k] = pair(k);
  b.auxiliary = [b.auxiliary[0], Math.min(b.auxiliary[1], b.houses[1] - 1)];
  const step = range("scenario", "sudden_event", FALLBACK_FIELDS.step);
  b.step = [step[0], Math.min(step[1], b.horizon[1])];
  b.discount = range("scenario", "discount", FALLBACK_FIELDS.discount);
  for (const k of ["theta", "b_th", "u", "w"]) b[k] = range("agent", k, FALLBACK_FIELDS[k]);
  const name = table.agent && table.agent.name;
  b.nameMax = name && Number.isFinite(name.max_length) ? name.max_length : FALLBACK_FIELDS.name;
  return b;
}

export function loadSaved() {
  try {
    const s = JSON.parse(localStorage.getItem(KEY) || "null");
    if (!(s && Array.isArray(s.agents) && s.agents.length && s.scenario && typeof s.scenario === "object")) return null;
    return { ...s, training: { ...DEFAULT_TRAINING, ...(s.training || {}) } };
  } catch {
    return null;
  }
}

export function store(state) {
  try {
    localStorage.setItem(KEY, JSON.stringify(state));
  } catch {
    /* storage disabled */
  }
}

/** Put a run's full config into the composer (the run view's "Open in composer"). */
export function loadConfig(config, label) {
  store({
    preset: null, modified: true, teamName: config.team.name || "",
    agents: config.team.agents.map((a) => ({ ...a })),
    scenarioBase: config.scenario.name || "custom", scenario: { ...config.scenario },
    training: { ...DEFAULT_TRAINING, episodes: config.episodes, seed: config.seed, reward: config.reward,
      learner: (config.learner && config.learner.algorithm) || "", label: label || "" },
  });
}

/** The preset the composer holds, if any (the Model view opens on it). */
export function savedPreset() {
  const s = loadSaved();
  return s && s.preset ? s.preset : null;
}

export function fromPreset(p, scenarios, training) {
  const sc = scenarios.find((s) => s.name === p.scenario) || scenarios[0];
  return {
    preset: p.name, modified: false, teamName: p.team.name || p.name,
    agents: p.team.agents.map((a) => ({ ...a })),
    scenarioBase: sc.name, scenario: { ...sc },
    training: { ...DEFAULT_TRAINING, ...(training || {}), reward: p.reward, label: "" },
  };
}

/** An input's text as the request sends it: a number where it reads as one, else the text (the server says why). */
export function parse(raw) {
  const s = String(raw ?? "").trim();
  if (s === "") return "";
  const n = Number(s);
  return Number.isFinite(n) ? n : s;
}

/** Team statistics: mean per capability, which attributes vary, decision models. */
export function teamStats(agents) {
  const n = agents.length;
  const vals = (k) => agents.map((a) => Number(a[k])).filter((x) => Number.isFinite(x));
  const mean = Object.fromEntries(CAPS.map((k) => {
    const v = vals(k);
    return [k, v.length ? v.reduce((s, x) => s + x, 0) / v.length : null];
  }));
  const varies = CAPS.filter((k) => new Set(vals(k)).size > 1);
  const thetas = agents.map((a) => (a.theta === null || a.theta === undefined ? "rational" : String(a.theta)));
  const noisy = agents.filter((a) => a.theta !== null && a.theta !== undefined).length;
  const decisionVaries = new Set(thetas).size > 1;
  const below = agents.filter((a) => Number(a.fire) < mean.fire || Number(a.rescue) < mean.rescue).length;
  return { n, mean, varies, noisy, decisionVaries, below, homogeneous: !varies.length && !decisionVaries };
}
