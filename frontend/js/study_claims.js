// Studies: the claims' verdict badge, each study's reference (can a team complete its scenario?) and the
// robustness table (every claim's verdict under every modelling variant the job ran).
import { card, h } from "./dom.js";
import { pct } from "./format.js";

// Three-valued verdict: agrees / contradicts when the deciding comparison's 95% CIs are separated, else
// inconclusive (the theme's warn colours). Results from before the verdict fall back to the yes/no.
export function verdictBadge(c) {
  const v = c.verdict || (c.agrees ? "agrees" : "contradicts");
  const cls = { agrees: "yes", contradicts: "no" }[v];
  const style = cls ? {} : { background: "var(--warn-soft)", color: "var(--warn)" };
  const why = { agrees: "the deciding comparison agrees beyond its 95% CIs",
    contradicts: "the deciding comparison contradicts the claim beyond its 95% CIs",
    inconclusive: "the deciding comparison's 95% CIs overlap" }[v] || "";
  return h("span", { class: `pill plain ${cls || ""} verdict`, style, title: why, "data-verdict": v }, v);
}

// Can the question be asked: the centralised full-information policy's completion rates on this scenario.
export function referenceNote(study) {
  const r = study.reference;
  if (!r) return null;
  const rate = (x) => pct(x.completion_rate, 1);
  return h("p", { class: `small ${r.meets ? "muted" : "notice err"}`, style: { margin: "6px 0 0" }, dataset: { reference: r.meets ? "met" : "not-met" } },
    `Reference (${r.eval.policy === "optimum" ? "optimum" : "heuristic, no bound"}: a centralised full-information policy, team ${r.variant}): `
    + `completes ${rate(r.train)} of trials in training and ${rate(r.eval)} in evaluation; `
    + `${r.meets ? "meets" : "does NOT meet"} the criterion of ${pct(r.criterion)}.`);
}

// Every claim's verdict under every modelling variant the job ran; "=" where the variant left the study's runs unchanged.
export function robustnessCard(rob) {
  const names = rob.variants || [];
  const ref = (v) => {
    const rs = Object.values(rob.studies || {}).map((per) => per[v] && per[v].reference).filter(Boolean);
    if (!rs.length) return "—";
    const lo = Math.min(...rs.map((r) => Math.min(r.train, r.eval)));
    return `${pct(lo)}${rs.every((r) => r.meets) ? "" : " (below criterion)"}`;
  };
  return card("Robustness: each claim under each modelling variant", { id: "robustness", sub: "defaults are not chosen by this table",
    body: h("div", { class: "table-wrap" }, h("table", { class: "data top", id: "robustness-table" },
      h("caption", { class: "sr-only" }, "Each claim's verdict under each modelling variant"),
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Claim"),
        ...names.map((v) => h("th", { scope: "col", title: (rob.descriptions || {})[v] || "" }, v)))),
      h("tbody", {}, ...(rob.claims || []).map((c) => h("tr", {},
        h("th", { scope: "row", title: c.statement }, c.id),
        ...names.map((v) => {
          const same = ((rob.studies || {})[c.study] || {})[v];
          return h("td", { dataset: { variant: v } }, verdictBadge({ verdict: c.verdicts[v], agrees: c.estimates[v] }),
            same && same.same_runs_as ? h("span", { class: "small faint", title: "this variant changes nothing the study uses" }, " =") : null);
        }))),
      h("tr", {}, h("th", { scope: "row" }, "Reference completion (lowest)"), ...names.map((v) => h("td", { class: "small" }, ref(v)))))),
    h("ul", { class: "small muted" }, ...names.map((v) => h("li", {}, h("code", {}, v), `: ${(rob.descriptions || {})[v] || ""}`)))),
  });
}
