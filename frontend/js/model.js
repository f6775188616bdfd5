// Model: heatmaps of the scenario's tables — fire and rescue transitions by joint capability, the
// observation model by sensing capability, the comm channel by comm capability — from GET /api/model.
import { api } from "./api.js";
import { chartBox, color, dataOf, heatTraces, plot } from "./charts.js";
import { csvButton } from "./csv.js";
import { card, fill, h, nextId } from "./dom.js";
import { replaceParams } from "./state/url.js";
import { savedPreset } from "./composer/state.js";

function slider(labelText, min, max, value, onInput) {
  const id = nextId("sl");
  const inp = h("input", { type: "range", id, min, max, step: 1, value: String(value) });
  const out = h("output", { for: id }, String(value));
  inp.addEventListener("input", () => {
    out.textContent = inp.value;
    onInput(Number(inp.value));
  });
  return { el: h("label", { class: "slider", for: id }, h("span", {}, labelText), inp, out), inp };
}

/** The CSV control `ctl`, after pointing chart `el` at it. */
function withData(el, ctl) {
  dataOf(el, ctl);
  return ctl;
}

function decreaseProb(matrix) {
  // P(next level < current level), per current level (level 0 cannot decrease)
  return matrix.map((row, i) => row.slice(0, i).reduce((a, b) => a + b, 0));
}

const LEVEL_LAYOUT = (xTitle, yTitle) => ({
  xaxis: { title: { text: xTitle }, type: "category", side: "bottom" },
  yaxis: { title: { text: yTitle }, type: "category", autorange: "reversed" },
  margin: { l: 64, r: 12, t: 12, b: 48 },
});

export function mount(root, { params }) {
  let preset = params.preset || savedPreset() || "disaster-relief";
  let m = null;

  const presetSel = h("select", { id: "model-preset" });
  const summary = h("p", { id: "model-summary" });
  root.append(h("div", { class: "page-head" },
    h("div", {}, h("h1", {}, "Model tables"),
      h("p", {}, "The HT Dec-POMDP's tables for a scenario: how a demand level moves given the joint capability "
        + "assigned to it, how accurately an agent senses a level, and how reliably a message arrives."), summary),
    h("div", { class: "actions" }, h("label", { for: "model-preset", class: "small muted" }, "Preset"), presetSel)));
  const body = h("div", { class: "stack", id: "model-body" });
  root.append(body);

  presetSel.addEventListener("change", () => {
    preset = presetSel.value;
    replaceParams({ preset });
    load();
  });

  async function load() {
    fill(body, h("div", { class: "notice" }, "Loading…"));
    try {
      m = await api.model(preset);
    } catch (e) {
      fill(body, h("div", { class: "notice err" }, `Could not load the model of ${preset}: ${e.message}`));
      return;
    }
    const sc = m.scenario;
    summary.textContent = `Scenario ${sc.name}: ${sc.houses} houses${sc.auxiliary ? ` (${sc.auxiliary} auxiliary)` : ""}, levels 0..${sc.levels - 1}, `
      + `${sc.rescue ? "fire and rescue" : "fire only"}, horizon ${sc.horizon}, discount ${sc.discount}, ${sc.comm.channel} comm channel.`;
    fill(body, 
      transitionCard("fire"),
      m.transition.rescue ? transitionCard("rescue") : null,
      h("div", { class: "grid two" }, observationCard(), commCard()),
      initialCard());
  }

  function levels() {
    return Array.from({ length: m.scenario.levels }, (_, i) => String(i));
  }

  function transitionCard(demand) {
    const entries = m.transition[demand];
    const kmax = entries[entries.length - 1].joint_capability;
    const isFire = demand === "fire";
    let k = Math.min(2, kmax);
    let cond = isFire ? false : 0; // neighbour burning (fire) or fire level (rescue)
    const matEl = chartBox(`${demand} transition matrix`);
    const overEl = chartBox(`${demand}: chance of lowering a level by joint capability`);
    const pick = () => entries.find((e) => e.joint_capability === k && (isFire ? e.neighbour_burning === cond : e.fire_level === cond));
    const condLabel = () => (isFire ? (cond ? "a neighbour burning" : "no neighbour burning") : `fire level ${cond}`);
    const draw = () => {
      const e = pick();
      const L = levels();
      plot(matEl, heatTraces(e.matrix, L, L, { hover: "level %{y} → %{x}: %{z:.3f}" }),
        { ...LEVEL_LAYOUT("next level", "current level"), uirevision: `${demand}-mat` });
      const rows = entries.filter((x) => (isFire ? x.neighbour_burning === cond : x.fire_level === cond));
      const z = rows.map((x) => decreaseProb(x.matrix));
      plot(overEl, heatTraces(z, L, rows.map((x) => String(x.joint_capability)), { hover: "k = %{y}, level %{x}: %{z:.3f}" }),
        { ...LEVEL_LAYOUT("current level", "joint capability k"), uirevision: `${demand}-over`,
          yaxis: { title: { text: "joint capability k" }, type: "category", autorange: true } });
      title.textContent = `P(next | current) with joint ${demand} capability ${k}, ${condLabel()}`;
      title2.textContent = `P(level goes down) by joint capability, ${condLabel()}`;
    };
    const title = h("h3", {});
    const title2 = h("h3", {});
    const kSlider = slider("joint capability k", 0, kmax, k, (v) => { k = v; draw(); });
    let condCtl;
    if (isFire) {
      const box = h("input", { type: "checkbox" });
      box.addEventListener("change", () => { cond = box.checked; draw(); });
      condCtl = h("label", { class: "check" }, box, "a neighbour is burning");
    } else {
      const sel = h("select", { "aria-label": "Fire level at the house" },
        ...levels().map((l) => h("option", { value: l }, `fire level ${l}`)));
      sel.addEventListener("change", () => { cond = Number(sel.value); draw(); });
      condCtl = sel;
    }
    setTimeout(draw);
    const csv = csvButton(() => ({
      name: `htlab-model-${preset}-${demand}-transition.csv`,
      columns: ["joint_capability", isFire ? "neighbour_burning" : "fire_level", "level", "next_level", "probability"],
      rows: entries.flatMap((e) => e.matrix.flatMap((row, i) => row.map((p, j) => ({
        joint_capability: e.joint_capability, neighbour_burning: e.neighbour_burning, fire_level: e.fire_level, level: i, next_level: j, probability: p,
      })))),
    }), "CSV", `Download the ${demand} transition table as CSV`);
    dataOf(matEl, csv);
    dataOf(overEl, csv);
    return card(`${isFire ? "Fire" : "Rescue"} transition`, {
      id: `model-${demand}`, sub: isFire ? "no capability: fires grow, faster beside a burning house" : "rescue is hindered by fire",
      actions: csv,
      body: [h("div", { class: "heat-controls" }, kSlider.el, condCtl),
        h("div", { class: "card-b grid two" }, h("div", {}, title, matEl), h("div", {}, title2, overEl))],
    });
  }

  function observationCard() {
    const demands = Object.keys(m.observation);
    let d = demands[0];
    let s = 2;
    const el = chartBox("observation matrix");
    const title = h("h3", {});
    const draw = () => {
      const e = m.observation[d].find((x) => x.sensing === s);
      plot(el, heatTraces(e.matrix, e.outcomes.map((o) => o.replace("level ", "")), levels(), { hover: "true %{y}, observed %{x}: %{z:.3f}" }),
        { ...LEVEL_LAYOUT("observed", "true level"), uirevision: "obs" });
      title.textContent = `P(observed | true ${d} level), sensing ${s}`;
    };
    const dSel = h("select", { "aria-label": "Demand" }, ...demands.map((x) => h("option", { value: x }, x)));
    dSel.addEventListener("change", () => { d = dSel.value; draw(); });
    const sSlider = slider("sensing", 0, 5, s, (v) => { s = v; draw(); });
    setTimeout(draw);
    return card("Observation", { id: "model-observation", sub: "exact with a chance that grows with sensing",
      actions: withData(el, csvButton(() => ({
        name: `htlab-model-${preset}-observation.csv`, columns: ["demand", "sensing", "level", "observed", "probability"],
        rows: demands.flatMap((dd) => m.observation[dd].flatMap((e) => e.matrix.flatMap((row, i) => row.map((p, j) => ({
          demand: dd, sensing: e.sensing, level: i, observed: e.outcomes[j], probability: p }))))),
      }), "CSV", "Download the observation table as CSV")),
      body: [h("div", { class: "heat-controls" }, dSel, sSlider.el), h("div", { class: "card-b" }, title, el)] });
  }

  function commCard() {
    const el = chartBox("communication outcomes by comm capability");
    const cols = ["intact", "corrupted", "lost"];
    setTimeout(() => plot(el, heatTraces(m.communication.map((c) => cols.map((k) => c[k])), cols,
      m.communication.map((c) => String(c.comm)), { hover: "comm %{y}: %{x} %{z:.3f}" }),
    { ...LEVEL_LAYOUT("message", "sender's comm capability"), uirevision: "comm" }));
    return card("Communication", { id: "model-comm", sub: `${m.scenario.comm.channel} channel`,
      actions: withData(el, csvButton(() => ({ name: `htlab-model-${preset}-communication.csv`, columns: ["comm", ...cols], rows: m.communication }),
        "CSV", "Download the communication table as CSV")),
      body: [h("div", { class: "heat-controls" }, h("span", { class: "muted" }, "A message carries the sender's observation and assignment.")),
        h("div", { class: "card-b" }, h("h3", {}, "P(outcome | comm capability)"), el)] });
  }

  function initialCard() {
    const el = chartBox("initial level distribution", { cls: "short" });
    const ds = Object.keys(m.initial);
    setTimeout(() => plot(el, ds.map((d, i) => ({ type: "bar", name: d, x: levels(), y: m.initial[d], marker: { color: color(i === 0 ? 2 : 0) },
      hovertemplate: `${d} level %{x}: %{y:.3f}<extra></extra>` })), {
      barmode: "group", xaxis: { title: { text: "level" }, type: "category" }, yaxis: { title: { text: "probability" }, rangemode: "tozero" }, uirevision: "init",
    }));
    return card("Initial demand levels", { id: "model-initial", sub: m.scenario.initial === "heavy" ? "heavy start" : "random start",
      actions: withData(el, csvButton(() => ({ name: `htlab-model-${preset}-initial.csv`, columns: ["demand", "level", "probability"],
        rows: ds.flatMap((d) => m.initial[d].map((p, l) => ({ demand: d, level: l, probability: p }))) }), "CSV", "Download the initial distribution as CSV")),
      body: h("div", { class: "card-b" }, el) });
  }

  api.presets().then((p) => {
    fill(presetSel, ...p.teams.map((t) => h("option", { value: t.name }, `${t.name} (${t.scenario}, ${t.agents} agents)`)));
    if (!p.teams.some((t) => t.name === preset)) preset = p.teams[0].name;
    presetSel.value = preset;
    load();
  }).catch((e) => fill(body, h("div", { class: "notice err" }, e.message)));
  return null;
}
