// The pictures of one replay step, each with its text: the houses on a line (true levels, agents as markers)
// with a table of the same numbers, the step's rewards and score, and per agent its belief as a small heatmap
// (house × level per demand, the true level outlined) and the messages it heard. Pure functions of the
// episode and the step index: the view (replay.js) repaints them on every step and on a theme switch.
import { color, heatScale, inkOn } from "../charts.js";
import { fill, h } from "../dom.js";
import { num } from "../format.js";

export const DEMANDS = ["fire", "rescue"];
const OUTCOME_TEXT = { intact: "intact", corrupted: "corrupted", lost: "lost" };

export function demandNames(ep) {
  return DEMANDS.slice(0, ep.demands);
}

export function houseName(ep, hIdx) {
  return `House ${hIdx + 1}${hIdx >= ep.houses ? " (auxiliary)" : ""}`;
}

/** An agent is called by its name in the team (as on the run page), else a0, a1, ... */
export function agentName(i, agents) {
  const a = agents && agents[i];
  return a && a.name ? a.name : `a${i}`;
}

function markerText(i, agents) {
  const name = agentName(i, agents);
  return name.length <= 3 ? name : String(i);
}

/** Agents at each house this step (none before the first step). */
function here(step, houses) {
  const at = Array.from({ length: houses }, () => []);
  (step.positions || []).forEach((p, i) => { if (at[p]) at[p].push(i); });
  return at;
}

function levelText(ep, levels) {
  return demandNames(ep).map((d, k) => `${d} ${levels[k]}`).join(", ");
}

/** One sentence on the step, for the live region and the picture's name. */
export function stepSentence(ep, t) {
  const s = ep.steps[t];
  const houses = s.levels.map((lv, i) => `house ${i + 1} ${levelText(ep, lv)}`).join("; ");
  const tail = s.complete ? ", complete" : "";
  return `Step ${t} of ${ep.horizon}: ${houses}; score ${num(s.score, 3)}${tail}`;
}

function marker(i, agents) {
  const bg = color(i);
  return h("span", { class: "rp-agent", style: { background: bg, color: inkOn(bg) }, title: agentName(i, agents) }, markerText(i, agents));
}

function meter(ep, demand, level) {
  const segs = [];
  for (let l = 1; l < ep.levels; l++) segs.push(h("i", { class: l <= level ? "on" : "" }));
  return h("div", { class: `rp-meter ${demand}` }, h("span", { class: "k" }, demand),
    h("span", { class: "segs" }, segs), h("span", { class: "v" }, String(level)));
}

/** The houses on a line: a role="img" picture named by the step's sentence; `tableId` holds its numbers. */
export function stage(ep, t, agents, tableId) {
  const s = ep.steps[t];
  const at = here(s, s.levels.length);
  const names = demandNames(ep);
  const houses = s.levels.map((lv, i) => h("li", {
    class: `rp-house${lv.every((v) => v === 0) ? " clear" : ""}${i >= ep.houses ? " aux" : ""}`, dataset: { house: i },
  }, h("div", { class: "rp-house-h" }, houseName(ep, i)), names.map((d, k) => meter(ep, d, lv[k])),
  h("div", { class: "rp-agents" }, at[i].map((a) => marker(a, agents)))));
  return h("div", { class: "rp-stage", id: "rp-stage", role: "img", "aria-label": stepSentence(ep, t), "aria-describedby": tableId },
    h("ol", { class: "rp-houses" }, houses),
    s.positions ? null : h("div", { class: "rp-start small muted" }, "Initial state: no agent has moved yet ",
      h("span", { class: "rp-agents" }, Array.from({ length: ep.agents }, (_, i) => marker(i, agents)))));
}

/** The picture's text equivalent: each house's true levels and the agents at it. */
export function stepTable(ep, t, agents, id) {
  const s = ep.steps[t];
  const at = here(s, s.levels.length);
  const names = demandNames(ep);
  return h("div", { class: "table-wrap" }, h("table", { class: "data", id },
    h("caption", { class: "sr-only" }, `Step ${t}: true levels of every house and where each agent is`),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "House"),
      names.map((d) => h("th", { scope: "col", class: "num" }, `${d[0].toUpperCase()}${d.slice(1)} level`)),
      h("th", { scope: "col" }, "Agents here"))),
    h("tbody", {}, s.levels.map((lv, i) => h("tr", { dataset: { house: i } },
      h("th", { scope: "row" }, houseName(ep, i)),
      lv.map((v, k) => h("td", { class: "num", dataset: { demand: names[k] } }, String(v))),
      h("td", { dataset: { col: "agents" } }, at[i].length ? at[i].map((a) => agentName(a, agents)).join(", ")
        : (s.positions ? "none" : "not placed yet")))))));
}

/** The step's numbers: step, system reward, score so far, completion. */
export function stats(ep, t) {
  const s = ep.steps[t];
  const stat = (label, value, sub, key) => h("div", { class: "stat", dataset: { stat: key } }, h("div", { class: "label" }, label),
    h("div", { class: "value" }, value), h("div", { class: "sub" }, sub || " "));
  let done = "not yet";
  if (s.complete) done = "complete";
  else if (t === ep.horizon) done = ep.failed ? "failed" : "not complete";
  const cs = ep.completion_step;
  return [
    stat("Step", `${t} / ${ep.horizon}`, t === 0 ? "initial state" : "steps taken", "t"),
    stat("System reward", s.rewards ? num(s.rewards.system, 3) : "—", "this step", "reward"),
    stat("Score so far", num(s.score, 3), `discounted; final ${num(ep.score, 3)}`, "score"),
    stat("Completion", done, cs === null ? "never complete in this trial" : `complete from step ${cs}`, "complete"),
  ];
}

function scaleAt(scale, u) {
  let k = 1;
  while (k < scale.length - 1 && scale[k][0] < u) k++;
  const [u0, c0] = scale[k - 1];
  const [u1, c1] = scale[k];
  const w = u1 > u0 ? Math.max(0, Math.min(1, (u - u0) / (u1 - u0))) : 0;
  const rgb = (x) => [1, 3, 5].map((j) => Number.parseInt(x.slice(j, j + 2), 16));
  const [a, b] = [rgb(c0), rgb(c1)];
  return `#${a.map((v, j) => Math.round(v + (b[j] - v) * w).toString(16).padStart(2, "0")).join("")}`;
}

/** Agent i's belief: a table per step, rows houses, columns the levels of each demand, each cell P(level) in
 *  percent shaded by the heatmaps' scale; the cell of the true level is outlined (and says so). */
function beliefTable(ep, s, i, agents) {
  const scale = heatScale();
  const names = demandNames(ep);
  const levels = Array.from({ length: ep.levels }, (_, l) => l);
  const cell = (p, truth) => {
    const bg = scaleAt(scale, Math.max(0, Math.min(1, p)));
    return h("td", { class: `rp-p${truth ? " truth" : ""}`, style: { background: bg, color: inkOn(bg) } },
      String(Math.round(100 * p)), truth ? h("span", { class: "sr-only" }, " (true level)") : null);
  };
  return h("div", { class: "table-wrap" }, h("table", { class: "rp-belief", dataset: { agent: i } },
    h("caption", { class: "sr-only" }, `${agentName(i, agents)}'s belief: percent per level of each house's demands; the true level is marked`),
    h("thead", {},
      h("tr", {}, h("td", {}), names.map((d) => h("th", { scope: "colgroup", colspan: ep.levels, class: `rp-d ${d}` }, d))),
      h("tr", {}, h("th", { scope: "col", class: "rp-hh" }, "House"), names.map(() => levels.map((l) => h("th", { scope: "col" }, String(l)))))),
    h("tbody", {}, s.beliefs[i].map((perDemand, hIdx) => h("tr", {},
      h("th", { scope: "row", class: "rp-hh" }, String(hIdx + 1)),
      perDemand.map((dist, k) => dist.map((p, l) => cell(p, s.levels[hIdx][k] === l))))))));
}

function messageList(ep, s, i, agents) {
  const heard = s.messages ? s.messages[i] : null;
  if (!heard) return h("p", { class: "small muted rp-heard" }, "No messages before the first step.");
  if (!heard.length) return h("p", { class: "small muted rp-heard" }, "Hears no teammate on this channel.");
  return h("ul", { class: "rp-heard" }, heard.map((m) => h("li", { dataset: { from: m.from, outcome: m.outcome } },
    h("span", { class: `rp-out ${m.outcome}` }, OUTCOME_TEXT[m.outcome] || m.outcome), " ",
    h("span", {}, `from ${agentName(m.from, agents)}`),
    m.outcome === "lost" ? h("span", { class: "muted" }, ": nothing arrived")
      : h("span", {}, `: at ${houseName(ep, m.house).toLowerCase()}, ${levelText(ep, m.observation)}`))));
}

/** One card per agent: where it is, what it saw, its belief reward, the messages it heard and its belief. */
export function agentCards(ep, t, agents) {
  const s = ep.steps[t];
  return ep.steps[0].beliefs.map((_, i) => {
    const pos = s.positions ? s.positions[i] : null;
    return h("section", { class: "card rp-agent-card", dataset: { agent: i }, "aria-labelledby": `rp-agent-${i}` },
      h("div", { class: "card-h" }, marker(i, agents), h("h3", { id: `rp-agent-${i}` }, `Agent ${agentName(i, agents)}`),
        h("span", { class: "small", dataset: { col: "at" } }, pos === null ? "not placed yet" : `at ${houseName(ep, pos).toLowerCase()}`)),
      h("div", { class: "card-b" },
        h("dl", { class: "kv small" },
          h("dt", {}, "Observed"), h("dd", { dataset: { col: "observed" } }, s.observations ? levelText(ep, s.observations[i]) : "—"),
          h("dt", {}, "Belief reward"), h("dd", { dataset: { col: "belief-reward" } }, s.rewards ? num(s.rewards.belief[i], 3) : "—"),
          h("dt", {}, "Heard"), h("dd", {}, messageList(ep, s, i, agents))),
        beliefTable(ep, s, i, agents)));
  });
}

/** Repaint every part of step t into its box. */
export function paintAll(boxes, ep, t, agents) {
  fill(boxes.stats, stats(ep, t));
  fill(boxes.stage, stage(ep, t, agents, "rp-table"));
  fill(boxes.table, stepTable(ep, t, agents, "rp-table"));
  fill(boxes.agents, agentCards(ep, t, agents));
}
