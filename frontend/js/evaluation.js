// How an evaluation summary is shown wherever one appears (run page, compare, studies): the team, then the
// baselines with the optimum first, each score also as its `potential_fraction` (the share of the way from
// random to the optimum), and the potential itself, labelled "heuristic (not a bound)" where it is not exact.
// Everything is the server's; summaries from before the potential existed have none of it and show none.
import { h } from "./dom.js";
import { num, pct } from "./format.js";

export const BASELINE_ORDER = ["optimum", "stay", "random", "worst"];
export const BASELINE_COLORS = { optimum: "#59a14f", random: "#9aa5b4", stay: "#edc948", worst: "#b07aa1" };
export const FRACTION_HELP = "share of the way from the random baseline's mean score to the optimum's";
export const HEURISTIC = "heuristic (not a bound)";
// what each reference knows, shown wherever it appears (issue 22)
export const POTENTIAL_HELP = "knows the state";
export const PLANNER_HELP = "knows the model, decides from its own belief";

/** The summary's baselines in display order (optimum, stay, random, worst, then any other). */
export function orderedBaselines(baselines) {
  const entries = Object.entries(baselines || {});
  const rank = (k) => (BASELINE_ORDER.includes(k) ? BASELINE_ORDER.indexOf(k) : BASELINE_ORDER.length);
  return entries.sort((a, b) => rank(a[0]) - rank(b[0]));
}

/** [name, stats] for the team and every baseline of an evaluation summary. */
export function policyRows(summary) {
  return [["team", summary.team], ...orderedBaselines(summary.baselines)];
}

export function isHeuristic(potential) {
  return Boolean(potential && potential.method && potential.method !== "exact");
}

/** The name a policy is shown under: the optimum of a heuristic potential says it is not a bound. */
export function policyName(name, potential) {
  return name === "optimum" && isHeuristic(potential) ? `optimum, ${HEURISTIC}` : name;
}

export function hasFraction(statsList) {
  return statsList.some((s) => s && s.potential_fraction !== undefined && s.potential_fraction !== null);
}

/** potential_fraction as text ("72%"), or "—". */
export function fractionText(stats, digits = 0) {
  const f = stats ? stats.potential_fraction : null;
  return f === null || f === undefined ? "—" : pct(f, digits);
}

/** One line on the potential: "Potential 10.57 — exact, 15,625 states, 1.2 s" (without the word "Potential"
 *  where a column says it), or null without one. */
export function potentialText(potential, { prefix = true } = {}) {
  if (!potential || potential.value === null || potential.value === undefined) return null;
  const how = isHeuristic(potential) ? HEURISTIC : "exact";
  const bits = [how];
  if (Number.isFinite(potential.states)) bits.push(`${potential.states.toLocaleString("en")} states`);
  if (Number.isFinite(potential.seconds)) bits.push(`${num(potential.seconds, 1)} s`);
  return `${prefix ? "Potential " : ""}${num(potential.value, 3)} — ${bits.join(", ")}`;
}

export function potentialNote(potential, attrs = {}) {
  const text = potentialText(potential);
  if (!text) return null;
  return h("div", { class: `small ${isHeuristic(potential) ? "heuristic" : "muted"}`, ...attrs,
    title: isHeuristic(potential) ? "a centralised full-information heuristic: the team may score above it" : FRACTION_HELP }, text);
}
