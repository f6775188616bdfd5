// A study's table of each variant beside its baselines (the optimum first, then the planner, each saying what it
// knows), its shares of the potential and of the planner, and its potential: every number is the server's
// (core.experiments.pipeline.beside); results from before the baselines, the potential or the planner show none.
import { h } from "./dom.js";
import { FRACTION_HELP, fractionText, hasFraction, hasPlannerFraction, isHeuristic, knowsNote, orderedBaselines,
  PLANNER_FRACTION_HELP, plannerFractionText, policyName, potentialText } from "./evaluation.js";
import { num } from "./format.js";

const note = (text) => h("span", { class: "faint small", style: { fontWeight: 400 } }, text);

/** Each variant beside its baselines and its shares of the potential and of the planner; null when the study
 *  holds no baselines (results from before they were kept). */
export function baselinesTable(name, study) {
  const vs = study.variants || [];
  const names = [];
  for (const v of vs) for (const [k] of orderedBaselines(v.baselines)) if (!names.includes(k)) names.push(k);
  if (!names.length) return null;
  const potentialOf = (v) => v.potential || (study.potential && study.potential[v.label]) || null;
  const plannerOf = (v) => v.planner || null;
  const withFraction = hasFraction(vs);
  const withPlanner = hasPlannerFraction(vs);
  const anyPotential = vs.some((v) => potentialText(potentialOf(v)));
  const heuristic = vs.some((v) => isHeuristic(potentialOf(v)));
  const plannerHeuristic = vs.some((v) => isHeuristic(plannerOf(v)));
  const head = (k) => policyName(k, heuristic ? { method: "heuristic" } : null, plannerHeuristic ? { method: "heuristic" } : null);
  const mean = (s) => (s && s.mean !== undefined ? num(s.mean, 3) : "—");
  // beside the partial-credit score, the completion-only one (system_w = 0) on the same trials, where stored
  const withOnly = vs.some((v) => v.completion_score !== undefined && v.completion_score !== null);
  const cell = (s) => [mean(s), withOnly && s && s.completion_score !== undefined && s.completion_score !== null
    ? h("div", { class: "small muted", dataset: { only: "" } }, `${num(s.completion_score, 3)} completion-only`) : null];
  // focusable: a table wider than the card scrolls, and a scrollable region must take the keyboard
  return h("div", { class: "table-wrap baselines", tabindex: "0", role: "region",
    "aria-label": `${study.figure}: each variant beside its baselines` },
  h("h3", { class: "table-title" }, "Each variant beside its baselines",
    withFraction ? note(` · of potential: ${FRACTION_HELP}`) : null,
    withPlanner ? note(` · of planner: ${PLANNER_FRACTION_HELP}`) : null,
    withOnly ? note(" · each score with partial credit, and below it the completion-only score (reward only with every demand at 0)") : null),
  h("table", { class: "data", id: `baselines-${name}` },
    h("caption", { class: "sr-only" }, `${study.figure}: each variant beside its baselines`),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, study.x_label || "variant"), h("th", { scope: "col", class: "num" }, "Team"),
      withFraction ? h("th", { scope: "col", class: "num", title: FRACTION_HELP }, "Of potential") : null,
      withPlanner ? h("th", { scope: "col", class: "num", title: PLANNER_FRACTION_HELP }, "Of planner") : null,
      ...names.map((k) => h("th", { scope: "col", class: "num" }, head(k), knowsNote(k))),
      anyPotential ? h("th", { scope: "col" }, "Potential") : null)),
    h("tbody", {}, vs.map((v) => h("tr", { dataset: { variant: v.label } },
      // a variant's note ("the same team as nh0: ...") needs room, or the wider table squeezes it a word a line
      h("th", { scope: "row", style: v.same_as ? { minWidth: "12em" } : null }, String(v.label),
        v.same_as ? h("div", { class: "small faint" }, v.note) : null),
      h("td", { class: "num" }, cell(v)),
      withFraction ? h("td", { class: "num", dataset: { col: "potential" } }, fractionText(v)) : null,
      withPlanner ? h("td", { class: "num", dataset: { col: "of-planner" } }, plannerFractionText(v)) : null,
      ...names.map((k) => h("td", { class: "num", dataset: { col: k }, title: policyName(k, potentialOf(v), plannerOf(v)) },
        cell((v.baselines || {})[k]))),
      anyPotential ? h("td", { class: `small ${isHeuristic(potentialOf(v)) ? "heuristic" : "muted"}` },
        potentialText(potentialOf(v), { prefix: false }) || "—") : null)))));
}
