// Team composer: agents as rows (capabilities, decision model, b_th, u, w), the paper's teams as starting
// points, scenario and training settings, and the launch of train jobs. The server validates; its 422
// names the field, and the message is shown at that input.
import { api } from "./api.js";
import { card, fill, h, icon, nextId, toast } from "./dom.js";
import { plot } from "./charts.js";
import { csvButton } from "./csv.js";
import { num } from "./format.js";
import { go } from "./state/url.js";

const KEY = "htlab.composer.v1";
const CAPS = ["fire", "rescue", "sensing", "comm"];
const CAP_LABEL = { fire: "Fire", rescue: "Rescue", sensing: "Sensing", comm: "Comm" };
const CAP_COLOR = { fire: "#e4572e", rescue: "#3b6fd8", sensing: "#17a398", comm: "#9b5de5" }; // as .cap.* in app.css
const NOISY_THETA = 5;
const MAX_SEEDS = 10;

let onSave = null;
const DEFAULT_TRAINING = { episodes: 500, seeds: 1, seed: 0, reward: "belief", evaluate: true, trials: 500, label: "" };

function loadSaved() {
  try {
    const s = JSON.parse(localStorage.getItem(KEY) || "null");
    if (!(s && Array.isArray(s.agents) && s.agents.length && s.scenario && typeof s.scenario === "object")) return null;
    return { ...s, training: { ...DEFAULT_TRAINING, ...(s.training || {}) } };
  } catch {
    return null;
  }
}

function save(state) {
  if (onSave) onSave();
  try {
    localStorage.setItem(KEY, JSON.stringify(state));
  } catch {
    /* storage disabled */
  }
}

/** Put a run's full config into the composer (the run view's "Open in composer"). */
export function loadConfig(config, label) {
  const state = {
    preset: null, modified: true, teamName: config.team.name || "",
    agents: config.team.agents.map((a) => ({ ...a })),
    scenarioBase: config.scenario.name || "custom", scenario: { ...config.scenario },
    training: { ...DEFAULT_TRAINING, episodes: config.episodes, seed: config.seed, reward: config.reward, label: label || "" },
  };
  save(state);
}

/** A capability as the profile chart shows it: invalid values (the server will say why) are left out. */
function capValue(v) {
  const n = typeof v === "number" ? v : Number.NaN;
  return Number.isInteger(n) && n >= 0 && n <= 5 ? n : null;
}

function parse(raw) {
  const s = String(raw ?? "").trim();
  if (s === "") return "";
  const n = Number(s);
  return Number.isFinite(n) ? n : s;
}

function fromPreset(p, scenarios, training) {
  const sc = scenarios.find((s) => s.name === p.scenario) || scenarios[0];
  return {
    preset: p.name, modified: false, teamName: p.team.name || p.name,
    agents: p.team.agents.map((a) => ({ ...a })),
    scenarioBase: sc.name, scenario: { ...sc },
    training: { ...DEFAULT_TRAINING, ...(training || {}), reward: p.reward, label: "" },
  };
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

export function mount(root) {
  let presets = null;
  let state = loadSaved();
  const errors = new Map(); // field -> message

  const topTrain = h("button", { type: "button", class: "btn primary", id: "launch-train-top" }, icon("play"), "Train");
  const topActions = h("div", { class: "actions" }, topTrain);
  const head = h("div", { class: "page-head" },
    h("div", {}, h("h1", {}, "Compose a team"),
      h("p", {}, "Each agent: fire, rescue, sensing and comm capability (0–5), a decision model (rational, or "
        + "noisy-rational with inverse temperature θ, Eq. 7), belief reward threshold b_th, uniform prior u, partial-credit weight w.")),
    topActions,
  );

  const presetSelect = h("select", { id: "preset-select", "aria-label": "Paper team to load" });
  const loadBtn = h("button", { type: "button", class: "btn", id: "load-preset" }, "Load");
  const presetNote = h("span", { class: "preset-note", id: "preset-note" });
  const tbody = h("tbody", {});
  const tfoot = h("tfoot", {});
  const summary = h("div", { class: "summary-bar", id: "team-summary", "aria-live": "polite" });
  const teamName = h("input", { type: "text", id: "team-name", class: "name-input", "aria-label": "Team name", placeholder: "team name", style: { width: "150px" } });
  const addBtn = h("button", { type: "button", class: "btn", id: "add-agent" }, icon("plus"), "Add agent");

  const profileEl = h("div", { class: "chart profile-chart", id: "team-profile", role: "img", "aria-label": "Capabilities of each agent" });
  const table = h("table", { class: "data team-table", id: "team-table" },
    h("caption", { class: "sr-only" }, "Agents of the team, one per row"),
    h("thead", {},
      h("tr", {},
        h("th", { class: "group-h", colspan: 2 }, ""),
        h("th", { class: "group-h group-start", colspan: 4 }, "Capabilities 0–5"),
        h("th", { class: "group-h group-start", colspan: 2 }, "Decision model"),
        h("th", { class: "group-h group-start", colspan: 3 }, "Belief & reward"),
        h("th", { class: "group-h" }, "")),
      h("tr", {},
        h("th", { scope: "col" }, "#"), h("th", { scope: "col" }, "Name"),
        ...CAPS.map((k, i) => h("th", { scope: "col", class: i === 0 ? "group-start" : "" },
          h("span", { class: "cap-dot", style: { background: CAP_COLOR[k] }, "aria-hidden": "true" }), CAP_LABEL[k])),
        h("th", { scope: "col", class: "group-start" }, "Decision"),
        h("th", { scope: "col", title: "inverse temperature of Eq. 7" }, "θ"),
        h("th", { scope: "col", class: "group-start", title: "belief reward threshold, in (0, 1]" }, "b_th"),
        h("th", { scope: "col", title: "uniform prior added to the predicted belief" }, "u"),
        h("th", { scope: "col", title: "partial-credit weight, in [0, 1]" }, "w"),
        h("th", { scope: "col" }, h("span", { class: "sr-only" }, "Actions")))),
    tbody, tfoot);

  const teamCard = card("Team", {
    id: "team-card",
    actions: h("div", { class: "row" }, presetSelect, loadBtn, csvButton(() => ({
      name: `htlab-team-${state.teamName || "custom"}.csv`,
      columns: ["agent", "name", ...CAPS, "theta", "b_th", "u", "w"],
      rows: state.agents.map((a, i) => ({ agent: i + 1, ...a, theta: a.theta ?? "rational" })),
    }), "CSV", "Download the team as CSV")),
    body: [
      h("div", { class: "row", style: { padding: "10px 14px", borderBottom: "1px solid var(--border)" } },
        h("label", { for: "team-name", class: "small muted" }, "Team name"), teamName, presetNote,
        h("span", { class: "spacer" }), addBtn),
      h("div", { class: "team-body" }, h("div", { class: "table-wrap" }, table),
        h("div", { class: "profile" }, h("h3", {}, "Capability profile ",
          h("span", { class: "faint small", style: { fontWeight: 400 } }, "per agent")), profileEl)),
      summary,
    ],
  });

  // ---- scenario and training settings -------------------------------------------------------
  const F = {}; // data-field -> input
  function field(label, input, { hint, cls, fieldName } = {}) {
    const id = input.id || nextId("in");
    input.id = id;
    if (fieldName) {
      input.dataset.field = fieldName;
      F[fieldName] = input;
    }
    return h("div", { class: `field ${cls || ""}` }, h("label", { for: id }, label), input,
      hint ? h("span", { class: "hint" }, hint) : null);
  }
  const numIn = (attrs) => h("input", { type: "number", inputmode: "numeric", ...attrs });

  const scenarioSelect = h("select", { id: "scenario-base" });
  const houses = numIn({ min: 1, max: 32, step: 1 });
  const aux = numIn({ min: 0, max: 31, step: 1 });
  const horizon = numIn({ min: 1, max: 500, step: 1 });
  const heavy = h("input", { type: "checkbox", id: "heavy-start" });
  const suddenOn = h("input", { type: "checkbox", id: "sudden-on" });
  const sudden = numIn({ min: 1, max: 500, step: 1, "aria-label": "Sudden event step" });
  const deadlineOn = h("input", { type: "checkbox", id: "deadline-on" });
  const deadline = numIn({ min: 1, max: 500, step: 1, "aria-label": "Deadline step" });
  const discount = numIn({ min: 0, max: 1, step: 0.01 });
  const channel = h("select", {}, ...["all", "ring", "none"].map((c) => h("option", { value: c }, c)));
  sudden.dataset.field = "scenario.sudden_event";
  F["scenario.sudden_event"] = sudden;
  deadline.dataset.field = "scenario.deadline";
  F["scenario.deadline"] = deadline;

  const scenarioCard = card("Scenario", {
    id: "scenario-card",
    body: h("div", { class: "card-b fields" },
      field("Base scenario", scenarioSelect, { cls: "full", fieldName: "scenario.name" }),
      field("Houses", houses, { fieldName: "scenario.houses", hint: "tasks on a line" }),
      field("Auxiliary houses", aux, { fieldName: "scenario.auxiliary", hint: "0 in training, 4 in evaluation" }),
      field("Horizon", horizon, { fieldName: "scenario.horizon", hint: "steps per episode" }),
      field("Discount", discount, { fieldName: "scenario.discount" }),
      h("div", { class: "field full" },
        h("label", { class: "check" }, heavy, "Heavy start (all demands ≥ 3)")),
      h("div", { class: "field" }, h("label", { class: "check", for: "sudden-on" }, suddenOn, "Sudden event at step"), sudden,
        h("span", { class: "hint" }, "evaluation only: fires jump to 4")),
      h("div", { class: "field" }, h("label", { class: "check", for: "deadline-on" }, deadlineOn, "Deadline at step"), deadline,
        h("span", { class: "hint" }, "failure if demands remain")),
      field("Comm channel", channel, { fieldName: "scenario.comm.channel", cls: "full" })),
  });
  F["scenario.initial"] = heavy;

  const episodes = numIn({ min: 1, max: 100000, step: 1 });
  const seeds = numIn({ min: 1, max: MAX_SEEDS, step: 1 });
  const seed = numIn({ min: 0, step: 1 });
  const rewardName = nextId("reward");
  const rewardBelief = h("input", { type: "radio", name: rewardName, value: "belief", id: "reward-belief" });
  const rewardSystem = h("input", { type: "radio", name: rewardName, value: "system", id: "reward-system" });
  const evaluate = h("input", { type: "checkbox", id: "evaluate-after" });
  const trials = numIn({ min: 1, max: 100000, step: 1, "aria-label": "Evaluation trials" });
  trials.dataset.field = "evaluation.trials";
  F["evaluation.trials"] = trials;
  const label = h("input", { type: "text", placeholder: "defaults to the preset name", maxlength: 64 });
  const rewardSeg = h("div", { class: "seg", role: "radiogroup", "aria-label": "Training reward", "data-field": "reward" },
    h("label", {}, rewardBelief, "belief"), h("label", {}, rewardSystem, "system"));
  F.reward = rewardSeg;

  const trainCard = card("Training", {
    id: "training-card",
    body: h("div", { class: "card-b fields" },
      field("Episodes", episodes, { fieldName: "episodes" }),
      field("Seeds", seeds, { fieldName: "seeds", hint: `runs of the same team, 1–${MAX_SEEDS}` }),
      field("First seed", seed, { fieldName: "seed" }),
      h("div", { class: "field" }, h("span", { class: "label", id: "reward-label" }, "Reward"), rewardSeg,
        h("span", { class: "hint" }, "agent belief or true state")),
      h("div", { class: "field full" }, h("label", { class: "check", for: "evaluate-after" }, evaluate, "Evaluate after training, trials:"),
        trials),
      field("Label", label, { fieldName: "label", cls: "full" })),
  });

  const launchBtn = h("button", { type: "button", class: "btn primary", id: "launch-train" }, icon("play"), "Train");
  const launchMsg = h("div", { id: "launch-error", role: "alert" });
  const modelLink = h("a", { href: "#/model", class: "small" }, "Model tables of this scenario");
  const plan = h("dl", { class: "kv plan", id: "launch-plan" });
  const launchCard = card("Launch", {
    id: "launch-card",
    body: h("div", { class: "card-b launch-box" }, plan, launchBtn, launchMsg,
      h("div", { class: "row between small" }, h("a", { href: "#/jobs", class: "small" }, "Jobs"), modelLink)),
  });

  const layout = h("div", { class: "stack" }, teamCard,
    h("div", { class: "grid three settings" }, scenarioCard, trainCard, launchCard));
  root.append(head, layout);

  // ---- state <-> inputs ---------------------------------------------------------------------
  function markModified() {
    if (state.preset && !state.modified) {
      state.modified = true;
      paintPresetNote();
    }
  }

  function paintPresetNote() {
    if (state.preset) {
      presetNote.textContent = state.modified ? `based on ${state.preset}, modified` : `paper team ${state.preset}`;
    } else {
      presetNote.textContent = "custom team";
    }
  }

  function capInput(i, k, a) {
    const inp = h("input", {
      type: "number", min: 0, max: 5, step: 1, value: String(a[k] ?? ""), "aria-label": `Agent ${i + 1} ${CAP_LABEL[k]} capability`,
      dataset: { field: `team.agents[${i}].${k}` },
    });
    inp.style.setProperty("--v", String(Math.max(0, Math.min(5, Number(a[k]) || 0))));
    inp.addEventListener("input", () => {
      a[k] = parse(inp.value);
      inp.style.setProperty("--v", String(Math.max(0, Math.min(5, Number(a[k]) || 0))));
      changed(inp);
    });
    return h("td", { class: `cap ${k} ${k === "fire" ? "group-start" : ""}` }, inp);
  }

  function floatInput(i, k, a, attrs) {
    const inp = h("input", {
      type: "number", step: "any", value: a[k] === null || a[k] === undefined ? "" : String(a[k]),
      "aria-label": `Agent ${i + 1} ${k}`, dataset: { field: `team.agents[${i}].${k}` }, ...attrs,
    });
    inp.addEventListener("input", () => {
      a[k] = parse(inp.value);
      changed(inp);
    });
    return inp;
  }

  function agentRow(a, i) {
    const name = h("input", { type: "text", class: "name", value: a.name || "", maxlength: 64, "aria-label": `Agent ${i + 1} name`,
      dataset: { field: `team.agents[${i}].name` } });
    name.addEventListener("input", () => {
      a.name = name.value;
      changed(name);
    });
    const theta = floatInput(i, "theta", a, { min: 0 });
    theta.setAttribute("aria-label", `Agent ${i + 1} theta (inverse temperature)`);
    const decision = h("select", { "aria-label": `Agent ${i + 1} decision model`, dataset: { field: `team.agents[${i}].decision` } },
      h("option", { value: "rational" }, "rational"), h("option", { value: "noisy" }, "noisy"));
    const rational = a.theta === null || a.theta === undefined;
    decision.value = rational ? "rational" : "noisy";
    theta.disabled = rational;
    if (rational) theta.value = "";
    decision.addEventListener("change", () => {
      if (decision.value === "rational") {
        a._theta = a.theta;
        a.theta = null;
        theta.value = "";
        theta.disabled = true;
      } else {
        a.theta = a._theta ?? NOISY_THETA;
        theta.value = String(a.theta);
        theta.disabled = false;
      }
      changed(decision);
    });
    const bth = floatInput(i, "b_th", a, { min: 0, max: 1, step: 0.01 });
    const u = floatInput(i, "u", a, { min: 0, step: 0.01 });
    const w = floatInput(i, "w", a, { min: 0, max: 1, step: 0.05 });
    const dup = h("button", { type: "button", class: "btn icon sm ghost", title: "Duplicate agent", "aria-label": `Duplicate agent ${i + 1}`,
      onclick: () => {
        const copy = { ...a, name: nextName(a.name) };
        delete copy._theta;
        state.agents.splice(i + 1, 0, copy);
        structural(() => tbody.querySelector(`input[data-field="team.agents[${i + 1}].name"]`));
      } }, icon("copy"));
    const del = h("button", { type: "button", class: "btn icon sm ghost danger", title: "Remove agent", "aria-label": `Remove agent ${i + 1}`,
      disabled: state.agents.length <= 1,
      onclick: () => {
        state.agents.splice(i, 1);
        structural(() => tbody.querySelectorAll("button[aria-label^='Remove agent']")[Math.min(i, state.agents.length - 1)] || addBtn);
      } }, icon("trash"));
    return h("tr", { dataset: { agent: String(i) } },
      h("td", { class: "agent-no" }, String(i + 1)),
      h("td", {}, name),
      ...CAPS.map((k) => capInput(i, k, a)),
      h("td", { class: "group-start" }, decision), h("td", {}, theta),
      h("td", { class: "group-start" }, bth), h("td", {}, u), h("td", {}, w),
      h("td", {}, h("div", { class: "row-actions" }, dup, del)));
  }

  function nextName(base) {
    const names = new Set(state.agents.map((a) => a.name));
    for (let k = state.agents.length; k < 100; k++) {
      if (!names.has(`a${k}`)) return `a${k}`;
    }
    return `${base || "a"}-copy`;
  }

  function renderTeam() {
    fill(tbody, ...state.agents.map(agentRow));
    renderSummary();
  }

  function renderSummary() {
    const st = teamStats(state.agents);
    fill(tfoot, h("tr", {},
      h("td", {}, ""), h("td", { class: "small" }, "Team mean"),
      ...CAPS.map((k, i) => h("td", { class: `num ${i === 0 ? "group-start" : ""}`, dataset: { mean: k } }, num(st.mean[k], 2))),
      h("td", { class: "group-start", colspan: 2 }, ""),
      h("td", { class: "group-start", colspan: 4 }, "")));
    scheduleProfile();
    paintPlan();
    const kinds = [...st.varies.map((k) => CAP_LABEL[k].toLowerCase()), ...(st.decisionVaries ? ["decision model"] : [])];
    fill(summary, 
      h("div", { class: "m" }, h("span", { class: "k" }, "Agents"), h("span", { class: "v" }, String(st.n))),
      h("div", { class: "m" }, h("span", { class: "k" }, "Decision models"),
        h("span", { class: "v" }, st.noisy ? `${st.noisy} noisy, ${st.n - st.noisy} rational` : "all rational")),
      h("div", { class: "m" }, h("span", { class: "k" }, "Below-mean agents"),
        h("span", { class: "v", title: "agents whose fire or rescue capability is below the team mean (the paper's n_h)" }, String(st.below))),
      h("span", { class: "spacer" }),
      h("span", { class: `badge ${st.homogeneous ? "homo" : "hetero"}`, id: "homogeneity" },
        st.homogeneous ? "Homogeneous team" : `Heterogeneous: ${kinds.join(", ")}`));
  }

  let profilePending = false;
  function scheduleProfile() {
    if (profilePending) return;
    profilePending = true;
    requestAnimationFrame(() => {
      profilePending = false;
      const x = state.agents.map((a, i) => a.name || `#${i + 1}`);
      plot(profileEl, CAPS.map((k) => ({
        type: "bar", name: CAP_LABEL[k].toLowerCase(), x, y: state.agents.map((a) => capValue(a[k])),
        marker: { color: CAP_COLOR[k] }, hovertemplate: `%{x}: ${CAP_LABEL[k].toLowerCase()} %{y}<extra></extra>`,
      })), {
        barmode: "group", bargap: 0.25, bargroupgap: 0.05, margin: { l: 28, r: 6, t: 8, b: 28 },
        yaxis: { range: [0, 5.2], dtick: 1, fixedrange: true }, xaxis: { type: "category", fixedrange: true, showgrid: false },
        showlegend: false, uirevision: "profile",
      }, { displayModeBar: false });
    });
  }

  function paintPlan() {
    if (!state) return;
    const tr = state.training;
    const sc = state.scenario;
    const st = teamStats(state.agents);
    const nSeeds = Number.isInteger(tr.seeds) ? tr.seeds : 1;
    const s0 = Number.isInteger(tr.seed) ? tr.seed : 0;
    fill(plan,
      h("dt", {}, "Team"), h("dd", {}, `${st.n} agents, ${st.homogeneous ? "homogeneous" : "heterogeneous"}`
        + `${state.preset ? ` (${state.preset}${state.modified ? ", modified" : ""})` : ""}`),
      h("dt", {}, "Scenario"), h("dd", {}, `${sc.houses} houses${sc.auxiliary ? ` + ${sc.auxiliary} aux` : ""}, horizon ${sc.horizon}`
        + `${sc.initial === "heavy" ? ", heavy" : ""}${sc.sudden_event ? `, event @${sc.sudden_event}` : ""}`),
      h("dt", {}, "Training"), h("dd", {}, `${tr.episodes} episodes, ${tr.reward} reward`),
      h("dt", {}, "Seeds"), h("dd", {}, nSeeds > 1 ? `${s0}–${s0 + nSeeds - 1} (${nSeeds} jobs)` : `${s0}`),
      h("dt", {}, "Evaluation"), h("dd", {}, tr.evaluate ? `${tr.trials} trials after training` : "none"));
  }

  function structural(focusTarget) {
    markModified();
    clearErrors();
    renderTeam();
    save(state);
    const el = typeof focusTarget === "function" ? focusTarget() : null;
    if (el) el.focus();
  }

  function changed(inp) {
    markModified();
    clearError(inp);
    renderSummary();
    save(state);
  }

  function paintScenario() {
    const sc = state.scenario;
    scenarioSelect.value = state.scenarioBase;
    if (scenarioSelect.value !== state.scenarioBase) {
      scenarioSelect.append(h("option", { value: state.scenarioBase }, `${state.scenarioBase} (from a run)`));
      scenarioSelect.value = state.scenarioBase;
    }
    houses.value = String(sc.houses ?? "");
    aux.value = String(sc.auxiliary ?? 0);
    horizon.value = String(sc.horizon ?? "");
    discount.value = String(sc.discount ?? "");
    heavy.checked = sc.initial === "heavy";
    suddenOn.checked = sc.sudden_event !== null && sc.sudden_event !== undefined;
    sudden.value = suddenOn.checked ? String(sc.sudden_event) : "10";
    sudden.disabled = !suddenOn.checked;
    deadlineOn.checked = sc.deadline !== null && sc.deadline !== undefined;
    deadline.value = deadlineOn.checked ? String(sc.deadline) : "30";
    deadline.disabled = !deadlineOn.checked;
    channel.value = (sc.comm && sc.comm.channel) || "all";
    const tr = state.training;
    episodes.value = String(tr.episodes);
    seeds.value = String(tr.seeds);
    seed.value = String(tr.seed);
    rewardBelief.checked = tr.reward !== "system";
    rewardSystem.checked = tr.reward === "system";
    evaluate.checked = !!tr.evaluate;
    trials.value = String(tr.trials);
    trials.disabled = !tr.evaluate;
    label.value = tr.label || "";
    label.placeholder = state.preset && !state.modified ? state.preset : "custom";
    teamName.value = state.teamName || "";
    const mp = presets && presets.teams.find((t) => t.name === state.preset)
      || (presets && presets.teams.find((t) => t.scenario === state.scenarioBase));
    modelLink.href = mp ? `#/model?preset=${encodeURIComponent(mp.name)}` : "#/model";
    paintButtons();
  }

  function paintButtons() {
    const n = state.training.seeds;
    for (const b of [launchBtn, topTrain]) b.lastChild.textContent = Number.isInteger(n) && n > 1 ? `Train ${n} seeds` : "Train";
  }

  function bindScenario(inp, key, conv = parse) {
    inp.addEventListener("input", () => {
      state.scenario[key] = conv(inp.value);
      markModified();
      clearError(inp);
      save(state);
    });
  }
  bindScenario(houses, "houses");
  bindScenario(aux, "auxiliary");
  bindScenario(horizon, "horizon");
  bindScenario(discount, "discount");
  heavy.addEventListener("change", () => {
    state.scenario.initial = heavy.checked ? "heavy" : "random";
    markModified();
    save(state);
  });
  // An optional step (sudden event, deadline): a checkbox switches its number input on and off.
  const bindOptionalStep = (toggle, input, key) => {
    toggle.addEventListener("change", () => {
      input.disabled = !toggle.checked;
      state.scenario[key] = toggle.checked ? parse(input.value) : null;
      clearError(input);
      markModified();
      save(state);
    });
    input.addEventListener("input", () => {
      state.scenario[key] = parse(input.value);
      clearError(input);
      save(state);
    });
  };
  bindOptionalStep(suddenOn, sudden, "sudden_event");
  bindOptionalStep(deadlineOn, deadline, "deadline");
  channel.addEventListener("change", () => {
    state.scenario.comm = { ...(state.scenario.comm || {}), channel: channel.value };
    markModified();
    save(state);
  });
  scenarioSelect.addEventListener("change", () => {
    const sc = presets.scenarios.find((s) => s.name === scenarioSelect.value);
    if (!sc) return;
    state.scenarioBase = sc.name;
    state.scenario = { ...sc };
    markModified();
    clearErrors();
    paintScenario();
    save(state);
  });
  const bindTraining = (inp, key, conv = parse) => inp.addEventListener("input", () => {
    state.training[key] = conv(inp.value);
    clearError(inp);
    if (key === "seeds") paintButtons();
    save(state);
  });
  bindTraining(episodes, "episodes");
  bindTraining(seeds, "seeds");
  bindTraining(seed, "seed");
  bindTraining(trials, "trials");
  bindTraining(label, "label", (v) => v);
  for (const r of [rewardBelief, rewardSystem]) {
    r.addEventListener("change", () => {
      state.training.reward = r.value;
      save(state);
    });
  }
  evaluate.addEventListener("change", () => {
    state.training.evaluate = evaluate.checked;
    trials.disabled = !evaluate.checked;
    save(state);
  });
  teamName.addEventListener("input", () => {
    state.teamName = teamName.value;
    save(state);
  });
  addBtn.addEventListener("click", () => {
    const last = state.agents[state.agents.length - 1];
    const a = last ? { ...last, name: nextName("a") } : { fire: 2, rescue: 2, sensing: 2, comm: 2, theta: null, b_th: 0.9, u: 0, w: 0.4, name: "a0" };
    delete a._theta;
    state.agents.push(a);
    structural(() => tbody.querySelector(`input[data-field="team.agents[${state.agents.length - 1}].fire"]`));
  });
  loadBtn.addEventListener("click", () => {
    const p = presets && presets.teams.find((t) => t.name === presetSelect.value);
    if (!p) return;
    state = fromPreset(p, presets.scenarios, { episodes: state.training.episodes, seeds: state.training.seeds,
      seed: state.training.seed, evaluate: state.training.evaluate, trials: state.training.trials });
    clearErrors();
    renderAll();
    save(state);
    toast(`Loaded ${p.name}: ${p.description}`);
  });

  // ---- errors at the field ------------------------------------------------------------------
  function fieldElement(field) {
    if (!field) return null;
    const f = field.replace(/^config\./, "");
    if (F[f]) return F[f];
    const direct = root.querySelector(`[data-field="${CSS.escape(f)}"]`);
    if (direct) return direct;
    // a team-level or scenario-level error that names no single input: the closest container
    if (f === "team.agents" || f === "team") return table;
    if (f.startsWith("scenario.initial")) return heavy;
    return null;
  }

  function showError(field, message) {
    const el = fieldElement(field);
    const text = message.replace(/^[\w.[\]]+: /, "");
    if (!el) return false;
    el.classList.add("invalid");
    el.setAttribute("aria-invalid", "true");
    const id = nextId("err");
    const msg = h("div", { class: "field-error", id, role: "alert", dataset: { errorFor: field } }, text);
    el.setAttribute("aria-describedby", id);
    const td = el.closest("td");
    if (td && el !== table) {
      td.classList.add("cell-error");
      td.append(msg);
    } else if (el === table) {
      summary.before(h("div", { class: "notice err", style: { margin: "10px 14px" }, dataset: { errorFor: field } }, message));
    } else {
      (el.closest(".field") || el.parentElement).append(msg);
    }
    errors.set(field, { el, msg });
    return true;
  }

  function clearError(inp) {
    for (const [f, { el, msg }] of errors) {
      if (el === inp || el.contains(inp)) {
        el.classList.remove("invalid");
        el.removeAttribute("aria-invalid");
        el.removeAttribute("aria-describedby");
        msg.remove();
        const td = el.closest("td");
        if (td) td.classList.remove("cell-error");
        errors.delete(f);
      }
    }
    fill(launchMsg);
  }

  function clearErrors() {
    for (const { el, msg } of errors.values()) {
      el.classList.remove("invalid");
      el.removeAttribute("aria-invalid");
      el.removeAttribute("aria-describedby");
      msg.remove();
      const td = el.closest("td");
      if (td) td.classList.remove("cell-error");
    }
    errors.clear();
    for (const n of root.querySelectorAll(".notice.err[data-error-for]")) n.remove();
    fill(launchMsg);
  }

  // ---- launch -------------------------------------------------------------------------------
  function agentBody(a) {
    const out = { name: a.name ?? "" };
    for (const k of [...CAPS, "b_th", "u", "w"]) out[k] = a[k];
    out.theta = a.theta === null || a.theta === undefined ? null : a.theta;
    return out;
  }

  function body(seedValue) {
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
    if (state.preset && !state.modified) b.preset = state.preset;
    const lab = String(tr.label || "").trim();
    if (lab) b.label = lab;
    else if (!state.preset || state.modified) b.label = state.teamName ? String(state.teamName).slice(0, 64) : "custom";
    if (tr.evaluate) b.evaluation = { trials: tr.trials };
    return b;
  }

  async function launch() {
    clearErrors();
    const tr = state.training;
    const n = tr.seeds;
    if (!Number.isInteger(n) || n < 1 || n > MAX_SEEDS) {
      showError("seeds", `seeds: must be an integer in 1..${MAX_SEEDS}, got ${JSON.stringify(n)}`);
      F.seeds.focus();
      return;
    }
    const first = Number.isInteger(tr.seed) ? tr.seed : 0;
    launchBtn.disabled = true;
    topTrain.disabled = true;
    const jobs = [];
    try {
      for (let k = 0; k < n; k++) {
        jobs.push(await api.submit(body(Number.isInteger(tr.seed) ? first + k : tr.seed)));
      }
    } catch (e) {
      const placed = showError(e.field, e.detail || e.message);
      fill(launchMsg, h("div", { class: "notice err" },
        jobs.length ? `${jobs.length} job(s) queued, then: ` : "Not launched: ", e.detail || e.message));
      const el = fieldElement(e.field);
      if (placed && el && el.focus) el.focus();
      else launchMsg.scrollIntoView({ block: "nearest" });
      launchBtn.disabled = false;
      topTrain.disabled = false;
      if (!jobs.length) return;
    }
    launchBtn.disabled = false;
    topTrain.disabled = false;
    toast(jobs.length === 1 ? `Queued job #${jobs[0].id} (run #${jobs[0].run_id})` : `Queued ${jobs.length} jobs`, "ok");
    go("jobs", null, { job: jobs[0].id });
  }
  launchBtn.addEventListener("click", launch);
  topTrain.addEventListener("click", launch);

  // ---- start --------------------------------------------------------------------------------
  function renderAll() {
    renderTeam();
    paintScenario();
    paintPresetNote();
    presetSelect.value = state.preset || presetSelect.value;
  }

  api.presets().then((p) => {
    presets = p;
    const groups = [
      ["Fig. 4a — heterogeneity in capabilities", (t) => /^fig4-nh\d$/.test(t.name)],
      ["Fig. 4b — with noisy decision-makers", (t) => /^fig4-nh\d-noisy$/.test(t.name)],
      ["Scenarios", (t) => !t.name.startsWith("fig4-")],
    ];
    fill(presetSelect, ...groups.map(([labelText, pick]) => h("optgroup", { label: labelText },
      ...p.teams.filter(pick).map((t) => h("option", { value: t.name, title: t.description }, `${t.name} · ${t.agents} agents`)))));
    fill(scenarioSelect, ...p.scenarios.map((s) => h("option", { value: s.name },
      `${s.name} — ${s.houses} houses${s.auxiliary ? ` (+${s.auxiliary} aux)` : ""}, horizon ${s.horizon}`)));
    if (!state) {
      const def = p.teams.find((t) => t.name === "fig4-nh1") || p.teams[0];
      state = fromPreset(def, p.scenarios);
      save(state);
    }
    renderAll();
  }).catch((e) => {
    root.append(h("p", { class: "notice err" }, `Could not load presets: ${e.message}`));
  });

  onSave = () => paintPlan();
  return () => {
    onSave = null;
    if (state) save(state);
  };
}
