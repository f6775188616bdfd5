// The team card: one row per agent (capabilities, decision model, b_th, u, w), add / duplicate / remove, the
// paper's teams to start from, the capability profile chart and the team summary bar.
import { chartBox, plot } from "../charts.js";
import { csvButton } from "../csv.js";
import { card, fill, h, icon } from "../dom.js";
import { num } from "../format.js";
import { CAP_COLOR, CAP_LABEL, CAPS, NOISY_THETA, parse, teamStats } from "./state.js";

const PRESET_GROUPS = [
  ["Fig. 4a — heterogeneity in capabilities", (t) => /^fig4-nh\d$/.test(t.name)],
  ["Fig. 4b — with noisy decision-makers", (t) => /^fig4-nh\d-noisy$/.test(t.name)],
  ["Scenarios", (t) => !t.name.startsWith("fig4-")],
];

export function teamCard(ctx) {
  const presetSelect = h("select", { id: "preset-select", "aria-label": "Paper team to load" });
  const loadBtn = h("button", { type: "button", class: "btn", id: "load-preset" }, "Load");
  const presetNote = h("span", { class: "preset-note", id: "preset-note" });
  const tbody = h("tbody", {});
  const tfoot = h("tfoot", {});
  const summary = h("div", { class: "summary-bar", id: "team-summary", "aria-live": "polite" });
  const teamName = h("input", { type: "text", id: "team-name", class: "name-input", "aria-label": "Team name", placeholder: "team name", style: { width: "150px" } });
  const addBtn = h("button", { type: "button", class: "btn", id: "add-agent" }, icon("plus"), "Add agent");
  const capsHead = h("th", { scope: "colgroup", class: "group-h group-start", colspan: 4 }, "Capabilities");

  const profileEl = chartBox("Capabilities of each agent, as in the team table", { id: "team-profile", cls: "profile-chart" });
  const table = h("table", { class: "data team-table", id: "team-table" },
    h("caption", { class: "sr-only" }, "Agents of the team, one per row"),
    h("thead", {},
      h("tr", {},
        h("td", { class: "group-h", colspan: 2 }),
        capsHead,
        h("th", { scope: "colgroup", class: "group-h group-start", colspan: 2 }, "Decision model"),
        h("th", { scope: "colgroup", class: "group-h group-start", colspan: 3 }, "Belief & reward"),
        h("td", { class: "group-h" })),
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
  ctx.fields.team = table;
  ctx.teamSummary = summary;

  const el = card("Team", {
    id: "team-card",
    actions: h("div", { class: "row" }, presetSelect, loadBtn, csvButton(() => ({
      name: `htlab-team-${ctx.state.teamName || "custom"}.csv`,
      columns: ["agent", "name", ...CAPS, "theta", "b_th", "u", "w"],
      rows: ctx.state.agents.map((a, i) => ({ agent: i + 1, ...a, theta: a.theta ?? "rational" })),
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

  // ---- rows -------------------------------------------------------------------------------------
  const capBar = (v) => {
    const [lo, hi] = ctx.bounds.capability;
    return String(Math.max(0, Math.min(1, ((Number(v) || 0) - lo) / (hi - lo || 1))));
  };

  function capInput(i, k, a) {
    const [lo, hi] = ctx.bounds.capability;
    const inp = h("input", {
      type: "number", min: lo, max: hi, step: 1, value: String(a[k] ?? ""), "aria-label": `Agent ${i + 1} ${CAP_LABEL[k]} capability`,
      dataset: { field: `team.agents[${i}].${k}` },
    });
    inp.style.setProperty("--v", capBar(a[k]));
    inp.addEventListener("input", () => {
      a[k] = parse(inp.value);
      inp.style.setProperty("--v", capBar(a[k]));
      ctx.changed(inp);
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
      ctx.changed(inp);
    });
    return inp;
  }

  function agentRow(a, i) {
    const agents = ctx.state.agents;
    const b = ctx.bounds;
    const name = h("input", { type: "text", class: "name", value: a.name || "", maxlength: b.nameMax, "aria-label": `Agent ${i + 1} name`,
      dataset: { field: `team.agents[${i}].name` } });
    name.addEventListener("input", () => {
      a.name = name.value;
      ctx.changed(name);
    });
    const theta = floatInput(i, "theta", a, { min: b.theta[0], max: b.theta[1] });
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
      ctx.changed(decision);
    });
    const bth = floatInput(i, "b_th", a, { min: b.b_th[0], max: b.b_th[1], step: 0.01 });
    const u = floatInput(i, "u", a, { min: b.u[0], max: b.u[1], step: 0.01 });
    const w = floatInput(i, "w", a, { min: b.w[0], max: b.w[1], step: 0.05 });
    const full = agents.length >= ctx.bounds.agents[1];
    const dup = h("button", { type: "button", class: "btn icon sm ghost", title: "Duplicate agent", "aria-label": `Duplicate agent ${i + 1}`,
      disabled: full,
      onclick: () => {
        const copy = { ...a, name: nextName(a.name) };
        delete copy._theta;
        agents.splice(i + 1, 0, copy);
        ctx.structural(() => tbody.querySelector(`input[data-field="team.agents[${i + 1}].name"]`));
      } }, icon("copy"));
    const del = h("button", { type: "button", class: "btn icon sm ghost danger", title: "Remove agent", "aria-label": `Remove agent ${i + 1}`,
      disabled: agents.length <= ctx.bounds.agents[0],
      onclick: () => {
        agents.splice(i, 1);
        ctx.structural(() => tbody.querySelectorAll("button[aria-label^='Remove agent']")[Math.min(i, agents.length - 1)] || addBtn);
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
    const agents = ctx.state.agents;
    const names = new Set(agents.map((a) => a.name));
    for (let k = agents.length; k < 100; k++) {
      if (!names.has(`a${k}`)) return `a${k}`;
    }
    return `${base || "a"}-copy`;
  }

  function render() {
    const [lo, hi] = ctx.bounds.capability;
    capsHead.textContent = `Capabilities ${lo}–${hi}`;
    addBtn.disabled = ctx.state.agents.length >= ctx.bounds.agents[1];
    fill(tbody, ...ctx.state.agents.map(agentRow));
    renderSummary();
  }

  function renderSummary() {
    const st = teamStats(ctx.state.agents);
    fill(tfoot, h("tr", {},
      h("td", {}, ""), h("td", { class: "small" }, "Team mean"),
      ...CAPS.map((k, i) => h("td", { class: `num ${i === 0 ? "group-start" : ""}`, dataset: { mean: k } }, num(st.mean[k], 2))),
      h("td", { class: "group-start", colspan: 2 }, ""),
      h("td", { class: "group-start", colspan: 4 }, "")));
    scheduleProfile();
    ctx.paintPlan();
    const kinds = [...st.varies.map((k) => CAP_LABEL[k].toLowerCase()), ...(st.decisionVaries ? ["decision model"] : [])];
    // the bar is a polite live region: redraw it only when what it says changes, not on every keystroke
    const sig = JSON.stringify([st.n, st.noisy, st.below, st.homogeneous, kinds]);
    if (summary.dataset.sig === sig) return;
    summary.dataset.sig = sig;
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

  /** A capability as the profile chart shows it: invalid values (the server will say why) are left out. */
  function capValue(v) {
    const [lo, hi] = ctx.bounds.capability;
    const n = typeof v === "number" ? v : Number.NaN;
    return Number.isInteger(n) && n >= lo && n <= hi ? n : null;
  }

  let profilePending = false;
  function scheduleProfile() {
    if (profilePending) return;
    profilePending = true;
    requestAnimationFrame(() => {
      profilePending = false;
      const agents = ctx.state.agents;
      const x = agents.map((a, i) => a.name || `#${i + 1}`);
      const hi = ctx.bounds.capability[1];
      plot(profileEl, CAPS.map((k) => ({
        type: "bar", name: CAP_LABEL[k].toLowerCase(), x, y: agents.map((a) => capValue(a[k])),
        marker: { color: CAP_COLOR[k] }, hovertemplate: `%{x}: ${CAP_LABEL[k].toLowerCase()} %{y}<extra></extra>`,
      })), {
        barmode: "group", bargap: 0.25, bargroupgap: 0.05, margin: { l: 28, r: 6, t: 8, b: 28 },
        yaxis: { range: [0, hi + 0.2], dtick: 1, fixedrange: true }, xaxis: { type: "category", fixedrange: true, showgrid: false },
        showlegend: false, uirevision: "profile",
      }, { displayModeBar: false });
    });
  }

  function paintPresetNote() {
    const s = ctx.state;
    if (s.preset) presetNote.textContent = s.modified ? `based on ${s.preset}, modified` : `paper team ${s.preset}`;
    else presetNote.textContent = "custom team";
  }

  function setPresets(p) {
    fill(presetSelect, ...PRESET_GROUPS.map(([labelText, pick]) => h("optgroup", { label: labelText },
      ...p.teams.filter(pick).map((t) => h("option", { value: t.name, title: t.description }, `${t.name} · ${t.agents} agents`)))));
  }

  function paint() {
    teamName.value = ctx.state.teamName || "";
    presetSelect.value = ctx.state.preset || presetSelect.value;
    paintPresetNote();
  }

  teamName.addEventListener("input", () => {
    ctx.state.teamName = teamName.value;
    ctx.save();
  });
  addBtn.addEventListener("click", () => {
    const agents = ctx.state.agents;
    if (agents.length >= ctx.bounds.agents[1]) return;
    const last = agents[agents.length - 1];
    const a = last ? { ...last, name: nextName("a") } : { fire: 2, rescue: 2, sensing: 2, comm: 2, theta: null, b_th: 0.9, u: 0, w: 0.4, name: "a0" };
    delete a._theta;
    agents.push(a);
    ctx.structural(() => tbody.querySelector(`input[data-field="team.agents[${agents.length - 1}].fire"]`));
  });
  loadBtn.addEventListener("click", () => ctx.loadPreset(presetSelect.value));

  return { el, render, renderSummary, paint, paintPresetNote, setPresets };
}
