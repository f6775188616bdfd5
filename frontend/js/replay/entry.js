// The ways into a replay from a run's evaluation: a click on a histogram bar opens a trial of that bin under
// that bar's policy, and a small block (a trial number and a policy, plus the team's best, median and worst
// trials) opens any trial with the keyboard as well as the mouse.
import { h, nextId } from "../dom.js";
import { num } from "../format.js";
import { go } from "../state/url.js";

const POLICIES = ["team", "random", "stay", "worst", "optimum", "planner"];

export function replayHash(runId, trial, policy = "team") {
  return `#/replay/${runId}?trial=${trial}&policy=${policy}`;
}

/** On a click on a bar of the histogram drawn from `groups` ([{policy, rows}] in trace order, rows the
 *  evaluation's trial rows the trace's values came from), open the replay of the bin's first trial. */
export function replayOnClick(chartEl, runId, groups) {
  if (!chartEl.on || chartEl.dataset.replayClick === "1") return;
  chartEl.dataset.replayClick = "1";
  chartEl.on("plotly_click", (data) => {
    const pt = data && data.points && data.points[0];
    if (!pt) return;
    const hit = topBar(chartEl, pt, data.event) || { curve: pt.curveNumber, idx: pt.pointNumbers || [pt.pointNumber] };
    const g = groups[hit.curve];
    const rows = (hit.idx || []).map((i) => g && g.rows[i]).filter(Boolean);
    if (!rows.length) return;
    const trial = Math.min(...rows.map((r) => r.trial));
    go("replay", runId, { trial, policy: g.policy });
  });
}

/** The bar the user sees under the pointer: plotly's "closest" point of overlaid histograms may be a bar drawn
 *  below another, so take the last-drawn visible trace whose bar at the clicked bin (found by its centre: each
 *  trace's bins are numbered from its own first) reaches the pointer's height. Null when plotly's internals
 *  are not there to ask. */
function topBar(gd, pt, event) {
  const ya = gd._fullLayout && gd._fullLayout.yaxis;
  const own = gd.calcdata && gd.calcdata[pt.curveNumber] && gd.calcdata[pt.curveNumber][pt.binNumber];
  if (!ya || !own || !event) return null;
  const half = (gd._fullData[pt.curveNumber].xbins || {}).size / 2 || 1e-9;
  const count = ya.p2c(event.clientY - gd.getBoundingClientRect().top - ya._offset);
  for (let c = gd.calcdata.length - 1; c >= 0; c--) {
    if (gd._fullData[c].visible !== true) continue;
    const cd = (gd.calcdata[c] || []).find((d) => Math.abs(d.p - own.p) < half);
    if (cd && cd.s > 0 && cd.s >= count) return { curve: c, idx: cd.pts };
  }
  return null;
}

/** Rows of the team's notable trials: best, median and worst score, and the first failure. */
function notable(trials) {
  const sorted = [...trials].sort((a, b) => b.score - a.score || a.trial - b.trial);
  if (!sorted.length) return [];
  const picks = [["best", sorted[0]], ["median", sorted[Math.floor((sorted.length - 1) / 2)]], ["worst", sorted[sorted.length - 1]]];
  const failed = trials.find((t) => t.failed);
  if (failed) picks.push(["first failed", failed]);
  return picks;
}

/** "Replay trial N as P" and a table of the team's notable trials, for the evaluation card. */
export function replayPicker(runId, ev) {
  const max = ev.protocol.trials - 1;
  const trial = h("input", { type: "number", id: nextId("rt"), min: 0, max, step: 1, value: "0" });
  const policy = h("select", { id: nextId("rp") }, POLICIES.map((p) => h("option", { value: p }, p)));
  const link = h("a", { class: "btn", id: "replay-trial", href: replayHash(runId, 0) }, "Replay trial 0");
  const sync = () => {
    const n = Math.max(0, Math.min(max, Math.trunc(Number(trial.value) || 0)));
    link.href = replayHash(runId, n, policy.value);
    link.textContent = `Replay trial ${n}${policy.value === "team" ? "" : ` (${policy.value})`}`;
  };
  trial.addEventListener("input", sync);
  policy.addEventListener("change", sync);
  const rows = notable(ev.trials).map(([which, t]) => h("tr", { dataset: { trial: t.trial } },
    h("th", { scope: "row" }, which), h("td", { class: "num" }, String(t.trial)), h("td", { class: "num" }, num(t.score, 3)),
    h("td", { class: "num" }, t.completion_step === null ? "never" : String(t.completion_step)),
    h("td", {}, h("a", { href: replayHash(runId, t.trial), "aria-label": `Replay trial ${t.trial} (${which})` }, "Replay"))));
  return h("div", { class: "card-b rp-picker", id: "replay-picker" },
    h("h3", {}, "Replay a trial ", h("span", { class: "small muted" }, "step by step; or click a histogram bar")),
    h("div", { class: "row", style: { marginTop: "8px", alignItems: "flex-end" } },
      h("div", { class: "field" }, h("label", { for: trial.id }, `Trial (0–${max})`), trial),
      h("div", { class: "field" }, h("label", { for: policy.id }, "Policy"), policy), link),
    rows.length ? h("div", { class: "table-wrap", style: { marginTop: "8px" } }, h("table", { class: "data", id: "replay-trials" },
      h("caption", { class: "sr-only" }, "The team's notable trials, to replay"),
      h("thead", {}, h("tr", {}, ["Team trial", "Trial", "Score", "Complete at", ""].map((c, i) =>
        h("th", { scope: "col", class: i && i < 4 ? "num" : "" }, c || h("span", { class: "sr-only" }, "Open"))))),
      h("tbody", {}, rows))) : null);
}
