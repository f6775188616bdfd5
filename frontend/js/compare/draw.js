// What the Compare page draws from GET /api/compare's `groups`: every number here is the server's (the
// groups' curves and pooled summaries, each run's evaluation summary); the page only picks and lays them out.
import { band, ciErrors, rgba } from "../charts.js";
import { h } from "../dom.js";
import { FRACTION_HELP, fractionText, HEURISTIC, isHeuristic, knowsText, PLANNER_FRACTION_HELP, plannerFractionText }
  from "../evaluation.js";
import { ci, num, pct } from "../format.js";

export const METRIC_LABEL = { system_score: "System score", belief_reward: "Belief reward" };

/** Per group: the raw values averaged over its seeds (faint), the band (mean ± std: the run's rolling std,
 *  or the std across seeds) and the mean. Four traces per group. */
export function curveTraces(groups, x, metric) {
  const traces = [];
  for (const g of groups) {
    const c = g.curves[metric];
    const several = g.run_ids.length > 1;
    traces.push({ x, y: c.raw_mean, mode: "lines", name: `${g.label} raw`, showlegend: false, legendgroup: g.key,
      line: { color: rgba(g.color, 0.22), width: 1 }, hoverinfo: "skip", connectgaps: false });
    traces.push(...band(x, c.mean, c.std, g.color, { legendgroup: g.key, opacity: several ? 0.16 : 0.1 }));
    traces.push({ x, y: c.mean, mode: "lines", name: g.label, legendgroup: g.key, line: { color: g.color, width: 2.2 },
      hovertemplate: `%{y:.3f}<extra>${g.label}${several ? ` (mean of ${g.run_ids.length})` : ""}</extra>` });
  }
  return traces;
}

/** The three bar charts: [title, value, low, high, plotly format] of a group's pooled summary. */
export const BARS = [
  ["score", "mean score", (s) => s.score.mean, (s) => ciAt(s.score, 0), (s) => ciAt(s.score, 1), ".3f"],
  ["failure", "failure rate", (s) => s.failure.rate, (s) => ciAt(s.failure, 0), (s) => ciAt(s.failure, 1), ".1%"],
  ["completion", "first completion step", (s) => s.completion_step.mean, (s) => ciAt(s.completion_step, 0),
    (s) => ciAt(s.completion_step, 1), ".1f"],
];

function ciAt(d, i) {
  return d && d.ci95 ? d.ci95[i] : null;
}

export function barTrace(groups, [, title, value, lo, hi, fmt]) {
  const ss = groups.map((g) => g.summary);
  const y = ss.map(value);
  return {
    type: "bar", x: groups.map((g) => g.label), y, marker: { color: groups.map((g) => g.color) },
    error_y: ciErrors(y, ss.map(lo), ss.map(hi)),
    hovertemplate: `%{x}<br>${title}: %{y:${fmt}}<extra></extra>`, showlegend: false,
  };
}

/** The team's potential and planner fractions and the optimum's and planner's scores of each run of a group, as
 *  its evaluations state them (one value per evaluated run; the server pools neither across seeds). */
function potentialOf(g, evaluations) {
  const evs = g.run_ids.map((id) => evaluations[String(id)]).filter(Boolean);
  const has = (f) => (t) => t && t[f] !== undefined && t[f] !== null;
  const means = (k) => [...new Set(evs.map((e) => (e.baselines && e.baselines[k] ? num(e.baselines[k].mean, 3) : null))
    .filter(Boolean))];
  return { fractions: evs.map((e) => e.team).filter(has("potential_fraction")), optima: means("optimum"),
    heuristic: evs.some((e) => isHeuristic(e.potential)),
    plannerFractions: evs.map((e) => e.team).filter(has("planner_fraction")), planners: means("planner"),
    plannerHeuristic: evs.some((e) => isHeuristic(e.planner)) };
}

export function summaryTable(groups, evaluations, teamOf) {
  const pots = groups.map((g) => potentialOf(g, evaluations));
  const withPotential = pots.some((p) => p.fractions.length || p.optima.length);
  const withPlanner = pots.some((p) => p.plannerFractions.length || p.planners.length); // none in old summaries
  const heuristic = pots.some((p) => p.heuristic);
  const col = (t, cls = "num", title = null) => h("th", { scope: "col", class: cls, title }, t);
  // what each reference knows, under the table (in a column's header it would wrap into a tall narrow block)
  const knows = [withPotential ? `optimum (the potential): ${knowsText("optimum")}` : null,
    withPlanner ? `planner: ${knowsText("planner")}` : null].filter(Boolean);
  return [h("table", { class: "data", id: "compare-summary" },
    h("caption", { class: "sr-only" }, "Summary of each configuration, pooled over its seeds' evaluation trials"),
    h("thead", {}, h("tr", {}, h("th", { scope: "col", class: "c" }, h("span", { class: "sr-only" }, "Colour")),
      col("Configuration", ""), col("Runs", ""), col("Trials"), col("Mean score"), col("95% CI"),
      col("Across seeds", "num", "95% t-interval of the seeds' mean scores (2 or more evaluated seeds)"),
      withPotential ? [col("Of potential", "num", `${FRACTION_HELP}; one value per evaluated seed`),
        col(heuristic ? `Optimum, ${HEURISTIC}` : "Optimum", "num", `the potential: ${knowsText("optimum")}`)] : null,
      withPlanner ? [col("Of planner", "num", `${PLANNER_FRACTION_HELP}; one value per evaluated seed`),
        col(pots.some((p) => p.plannerHeuristic) ? "Planner, heuristic" : "Planner", "num", `the planner: ${knowsText("planner")}`)] : null,
      col("Failure"), col("First completion"), col("Training (last 20)"))),
    h("tbody", {}, groups.map((g, i) => {
      const s = g.summary;
      return h("tr", { dataset: { group: g.key } },
        h("td", { class: "c" }, h("span", { class: "swatch-cell", style: { background: g.color } })),
        h("th", { scope: "row" }, g.label, h("div", { class: "small faint" }, teamOf(g.run_ids[0]))),
        h("td", { class: "small" }, g.run_ids.map((id) => `#${id}`).join(" ")),
        h("td", { class: "num" }, s.trials ? String(s.trials) : "—"),
        h("td", { class: "num" }, num(s.score.mean, 3)),
        h("td", { class: "num small muted" }, ci(s.score.ci95)),
        h("td", { class: "num small muted", dataset: { col: "seeds" } }, s.seed_score && s.seed_score.ci95 ? ci(s.seed_score.ci95) : "—"),
        withPotential ? [
          h("td", { class: "num", dataset: { col: "potential" } }, pots[i].fractions.length
            ? pots[i].fractions.map((t) => fractionText(t)).join(" · ") : "—"),
          h("td", { class: "num", dataset: { col: "optimum" } }, pots[i].optima.join(" · ") || "—")] : null,
        withPlanner ? [
          h("td", { class: "num", dataset: { col: "of-planner" } }, pots[i].plannerFractions.length
            ? pots[i].plannerFractions.map((t) => plannerFractionText(t)).join(" · ") : "—"),
          h("td", { class: "num", dataset: { col: "planner" } }, pots[i].planners.join(" · ") || "—")] : null,
        h("td", { class: "num" }, pct(s.failure.rate, 1)), h("td", { class: "num" }, num(s.completion_step.mean, 1)),
        h("td", { class: "num" }, num(s.training_score_last20, 2)));
    }))),
  knows.length ? h("p", { class: "small muted card-b", id: "compare-knows" }, `${knows.join("; ")}.`) : null];
}
