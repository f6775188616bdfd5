// The sweep card: any numeric field of the composer (an agent's capabilities, θ, b_th, u, w; the scenario's
// houses, horizon, discount, event and deadline steps, comm channel; training episodes) switched to "vary" over
// a list of values ("0.5, 1, 2, 5") or a range ("0.5:5:4": 4 values from 0.5 to 5). A second field makes a grid.
// With a field varied, Launch submits one sweep job (points x seeds, trained stacked); the server checks every
// value against the field's bounds and its 422 is shown at the row it names.
import { card, fill, h, icon, nextId, toast } from "../dom.js";
import { CAP_LABEL, CAPS } from "./state.js";

// How many fields and values: GET /api/presets `limits` (sweep_fields, sweep_values), read into ctx.bounds.

export const FIELD_GROUPS = [
  ["Each agent (or one)", [...CAPS.map((k) => [k, `${CAP_LABEL[k]} capability`]), ["theta", "θ, inverse temperature"],
    ["b_th", "b_th, belief threshold"], ["u", "u, uniform prior"], ["w", "w, partial credit"]]],
  ["Scenario", [["houses", "Houses"], ["auxiliary", "Auxiliary houses"], ["horizon", "Horizon"], ["discount", "Discount"],
    ["sudden_event", "Sudden event step"], ["deadline", "Deadline step"], ["comm.channel", "Comm channel"]]],
  ["Training", [["episodes", "Episodes"]]],
];
export const AGENT_FIELDS = new Set(FIELD_GROUPS[0][1].map(([k]) => k));
const INT_FIELDS = new Set([...CAPS, "houses", "auxiliary", "horizon", "sudden_event", "deadline", "episodes"]);
const NONE_WORDS = new Set(["null", "none", "rational", "off"]);
const RANGE = /^\s*(-?\d*\.?\d+(?:e[-+]?\d+)?)\s*:\s*(-?\d*\.?\d+(?:e[-+]?\d+)?)\s*:\s*(\d+)\s*$/i;

/** The values a row's text means: a list, or lo:hi:n evenly spaced. {values, error}: the error is the
 *  browser's only check (the count, the form); the ranges are the server's. */
export function parseValues(field, text, most = 16) {
  const s = String(text || "").trim();
  if (!s) return { values: [], error: "list some values, e.g. 0.5, 1, 2, 5, or a range lo:hi:n" };
  const m = s.match(RANGE);
  let values;
  if (m) {
    const [a, b, n] = [Number(m[1]), Number(m[2]), Number(m[3])];
    if (n < 1 || n > most) return { values: [], error: `a range lo:hi:n takes n in 1..${most}` };
    values = Array.from({ length: n }, (_, k) => (n === 1 ? a : a + ((b - a) * k) / (n - 1)));
    values = values.map((v) => Number(v.toPrecision(12)));
    if (INT_FIELDS.has(field) && values.some((v) => !Number.isInteger(v))) {
      return { values: [], error: `${field} takes whole numbers: ${s} does not step by whole numbers` };
    }
  } else {
    values = s.split(",").map((x) => x.trim()).filter(Boolean).map((x) => {
      if (NONE_WORDS.has(x.toLowerCase())) return null;
      const n = Number(x);
      return Number.isFinite(n) ? n : x;
    });
  }
  if (!values.length) return { values: [], error: "list some values" };
  if (values.length > most) return { values, error: `at most ${most} values, got ${values.length}` };
  return { values, error: null };
}

/** The vary entries of the state that have values, as the sweep job's `vary` (null when nothing is varied). */
export function varyBody(state) {
  const rows = (state.sweep && state.sweep.vary) || [];
  if (!rows.length) return null;
  return rows.map((r) => {
    const out = { field: r.field, values: parseValues(r.field, r.text).values };
    if (AGENT_FIELDS.has(r.field)) out.agents = r.agents === "all" || r.agents === undefined ? "all" : [Number(r.agents)];
    return out;
  });
}

/** {points, rows}: how many points the varied fields make (their product), or null when nothing is varied. */
export function sweepSize(state) {
  const rows = (state.sweep && state.sweep.vary) || [];
  if (!rows.length) return null;
  return { points: rows.reduce((n, r) => n * Math.max(1, parseValues(r.field, r.text).values.length), 1), fields: rows.length };
}

/** Mark the composer's inputs a sweep varies (a dashed outline, and a title with the values), so the team
 *  table and the settings show which of their values the sweep replaces. */
export function markVaried(ctx) {
  for (const el of ctx.root.querySelectorAll(".varied")) {
    el.classList.remove("varied");
    el.removeAttribute("title");
  }
  const rows = (ctx.state && ctx.state.sweep && ctx.state.sweep.vary) || [];
  for (const r of rows) {
    const { values } = parseValues(r.field, r.text);
    const names = !AGENT_FIELDS.has(r.field) ? [r.field === "episodes" ? "episodes" : `scenario.${r.field}`]
      : (r.agents === "all" || r.agents === undefined ? ctx.state.agents.map((_, k) => k) : [Number(r.agents)])
        .map((k) => `team.agents[${k}].${r.field}`);
    for (const name of names) {
      const el = ctx.root.querySelector(`[data-field="${CSS.escape(name)}"]`);
      if (!el) continue;
      el.classList.add("varied");
      el.title = `varied by the sweep over ${values.map((x) => (x === null ? "off" : x)).join(", ") || "no values yet"}`;
    }
  }
}

function defaultText(field) {
  return { theta: "0.5, 1, 2, 5", b_th: "0.5:0.9:3", u: "0, 0.01, 0.1", w: "0, 0.4, 0.8", horizon: "10, 20, 30",
    houses: "2, 3, 4", discount: "0.9, 0.95, 0.99", episodes: "200, 500", "comm.channel": "all, ring, none" }[field] || "1, 2, 3";
}

export function varyCard(ctx) {
  const list = h("div", { class: "vary-rows stack", id: "vary-rows" });
  const addBtn = h("button", { type: "button", class: "btn", id: "vary-add" }, icon("plus"), "Vary a field");
  const el = card("Sweep", {
    id: "sweep-card",
    sub: "vary up to two fields: every value (every pair, for two) is trained once per seed",
    body: h("div", { class: "card-b stack" },
      h("p", { class: "small muted", style: { margin: 0 } }, "Values as a list (0.5, 1, 2, 5; “rational” for θ, “off” for an "
        + "event step) or a range lo:hi:n (0.5:5:4 is 0.5, 2, 3.5, 5). The other fields keep the values above. "
        + "Launch then starts one sweep job instead of train jobs."),
      list, h("div", { class: "row" }, addBtn)),
  });

  const rows = () => {
    ctx.state.sweep = ctx.state.sweep || { vary: [] };
    return ctx.state.sweep.vary;
  };

  function changed(inp) {
    if (inp) ctx.errors.clear(inp);
    ctx.save();
    ctx.paintButtons();
  }

  function row(r, i) {
    const F = ctx.fields;
    const fieldSel = h("select", { id: `vary-field-${i}`, dataset: { field: `vary[${i}].field` } },
      ...FIELD_GROUPS.map(([label, opts]) => h("optgroup", { label }, ...opts.map(([k, t]) => h("option", { value: k }, t)))));
    fieldSel.value = r.field;
    const agentSel = h("select", { id: `vary-agents-${i}`, dataset: { field: `vary[${i}].agents` } },
      h("option", { value: "all" }, "all agents"),
      ...ctx.state.agents.map((a, k) => h("option", { value: String(k) }, `agent ${k + 1}${a.name ? ` (${a.name})` : ""}`)));
    agentSel.value = r.agents === undefined ? "all" : String(r.agents);
    if (agentSel.value === "") agentSel.value = "all";
    const values = h("input", { type: "text", id: `vary-values-${i}`, value: r.text, spellcheck: "false", autocomplete: "off",
      dataset: { field: `vary[${i}].values` } });
    const preview = h("span", { class: "hint", id: nextId("vary-preview"), "aria-live": "polite" });
    values.setAttribute("aria-describedby", preview.id);
    F[`vary[${i}].field`] = fieldSel;
    F[`vary[${i}].agents`] = agentSel;
    F[`vary[${i}].values`] = values;
    const whole = h("span", { class: "vary-whole muted small" });
    const agentField = h("div", { class: "field" }, h("label", { for: agentSel.id }, "Of"), agentSel, whole);
    const paintRow = () => {
      const agent = AGENT_FIELDS.has(r.field);
      agentSel.hidden = !agent;
      whole.hidden = agent;
      whole.textContent = r.field === "episodes" ? "every run's training" : "the scenario";
      const { values: v, error } = parseValues(r.field, r.text, ctx.bounds.sweep_values[1]);
      preview.textContent = error || `${v.length} value${v.length === 1 ? "" : "s"}: ${v.map((x) => (x === null ? (r.field === "theta" ? "rational" : "off") : x)).join(", ")}`;
      preview.classList.toggle("warn-text", Boolean(error));
    };
    fieldSel.addEventListener("change", () => {
      r.field = fieldSel.value;
      r.text = defaultText(r.field);
      values.value = r.text;
      paintRow();
      changed(fieldSel);
    });
    agentSel.addEventListener("change", () => {
      r.agents = agentSel.value === "all" ? "all" : Number(agentSel.value);
      changed(agentSel);
    });
    values.addEventListener("input", () => {
      r.text = values.value;
      paintRow();
      changed(values);
    });
    const remove = h("button", { type: "button", class: "btn icon sm ghost danger", "aria-label": `Stop varying field ${i + 1}`,
      title: "Stop varying this field", onclick: () => {
        rows().splice(i, 1);
        ctx.errors.clearAll();
        render();
        changed();
        addBtn.focus();
      } }, icon("trash"));
    paintRow();
    return h("div", { class: "vary-row fields", dataset: { vary: String(i) } },
      h("div", { class: "field" }, h("label", { for: fieldSel.id }, i ? "and vary (grid)" : "Vary"), fieldSel),
      agentField,
      h("div", { class: "field vary-values" }, h("label", { for: values.id }, "over the values"), values, preview),
      h("div", { class: "vary-remove" }, remove));
  }

  function render() {
    if (!ctx.state) return;
    const rs = rows();
    for (const r of rs) if (AGENT_FIELDS.has(r.field) && r.agents !== "all" && !(Number(r.agents) < ctx.state.agents.length)) r.agents = "all";
    fill(list, ...(rs.length ? rs.map(row) : [h("p", { class: "small faint", style: { margin: 0 } },
      "Nothing varied: Launch trains the team above.")]));
    addBtn.disabled = rs.length >= ctx.bounds.sweep_fields[1];
    addBtn.lastChild.textContent = rs.length ? "Vary a second field (grid)" : "Vary a field";
  }

  /** A settings field's "vary" switch: that field becomes the next varied one (or its row gets focus). */
  ctx.varyField = (field) => {
    const rs = rows();
    let i = rs.findIndex((r) => r.field === field);
    if (i < 0) {
      if (rs.length >= ctx.bounds.sweep_fields[1]) {
        toast(`A sweep varies at most ${ctx.bounds.sweep_fields[1]} fields: stop varying one in the Sweep card first`, "err");
        list.scrollIntoView({ block: "nearest" });
        return;
      }
      rs.push({ field, agents: "all", text: defaultText(field) });
      i = rs.length - 1;
      render();
      changed();
    }
    const inp = list.querySelector(`#vary-values-${i}`);
    if (inp) {
      inp.scrollIntoView({ block: "center" });
      inp.focus();
    }
  };

  addBtn.addEventListener("click", () => {
    const rs = rows();
    if (rs.length >= ctx.bounds.sweep_fields[1]) return;
    const field = rs.length ? "b_th" : "theta";
    rs.push({ field, agents: field === "theta" ? 0 : "all", text: defaultText(field) });
    render();
    changed();
    const inp = list.querySelector(`#vary-values-${rs.length - 1}`);
    if (inp) inp.focus();
  });

  return { el, render };
}
