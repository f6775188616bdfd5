// How an evaluation summary is shown wherever one appears (run page, compare, studies, sweeps, search): the team,
// then the baselines with the optimum first and the planner after it, each score also as its `potential_fraction`
// (the share of the way from random to the optimum) and its `planner_fraction` (from random to the planner), and
// the potential itself, labelled "heuristic (not a bound)" where it is not exact. Each reference says what it
// knows. Everything is the server's; summaries from before the potential (or the planner) have none of it and
// show none.
import { h } from "./dom.js";
import { num, pct } from "./format.js";

export const BASELINE_ORDER = ["optimum", "planner", "stay", "random", "worst"];
export const BASELINE_COLORS = { optimum: "#59a14f", planner: "#2f8f9d", random: "#9aa5b4", stay: "#edc948", worst: "#b07aa1" };
export const FRACTION_HELP = "share of the way from the random baseline's mean score to the optimum's";
export const HEURISTIC = "heuristic (not a bound)";
// what each reference knows, shown wherever it appears (issue 22)
export const POTENTIAL_HELP = "knows the state";
export const PLANNER_HELP = "knows the model, decides from its own belief";
export const PLANNER_FRACTION_HELP = `share of the way from the random baseline's mean score to the planner's (${PLANNER_HELP})`;

/** What a policy knows, or null: the optimum (the potential) knows the state; the planner knows the model and
 *  decides from its own belief. `about` is the summary's `potential` or `planner` where the server says it. */
export function knowsText(name, about = null) {
  if (about && typeof about.knows === "string" && about.knows) return about.knows;
  if (name === "optimum" || name === "potential") return POTENTIAL_HELP;
  if (name === "planner") return PLANNER_HELP;
  return null;
}

/** The sub-label under a policy's name ("knows the state"), or null for a policy without one. */
export function knowsNote(name, about = null) {
  const text = knowsText(name, about);
  // wraps even under a header that does not (a long label would widen its column and squeeze the others)
  return text ? h("div", { class: "small faint knows", dataset: { knows: name }, style: { whiteSpace: "normal", fontWeight: 400 } }, text)
    : null;
}

/** The summary's baselines in display order (optimum, planner, stay, random, worst, then any other). */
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

/** The name a policy is shown under: the optimum of a heuristic potential says it is not a bound, and a planner
 *  on the look-ahead heuristic (beyond the exact budget) says it is heuristic. */
export function policyName(name, potential, planner = null) {
  if (name === "optimum" && isHeuristic(potential)) return `optimum, ${HEURISTIC}`;
  if (name === "planner" && isHeuristic(planner)) return "planner, heuristic";
  return name;
}

export function hasFraction(statsList) {
  return statsList.some((s) => s && s.potential_fraction !== undefined && s.potential_fraction !== null);
}

/** potential_fraction as text ("72%"), or "—". */
export function fractionText(stats, digits = 0) {
  const f = stats ? stats.potential_fraction : null;
  return f === null || f === undefined ? "—" : pct(f, digits);
}

export function hasPlannerFraction(statsList) {
  return statsList.some((s) => s && s.planner_fraction !== undefined && s.planner_fraction !== null);
}

/** planner_fraction as text ("88%"), or "—". */
export function plannerFractionText(stats, digits = 0) {
  const f = stats ? stats.planner_fraction : null;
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
