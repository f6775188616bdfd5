// A run's learning curve that grows while the run trains: the first request gets every point, then
// ?after=<last episode> returns only the new ones, appended with Plotly.extendTraces. The user's zoom
// and hidden traces are never reset (uirevision, and no full redraw while polling).
import { api, poll } from "./api.js";
import { extend, plot, rgba, SERIES } from "./charts.js";

const ACTIVE = new Set(["queued", "running"]);

function columns(points) {
  const x = points.map((p) => p.episode);
  return {
    x,
    ys: [
      points.map((p) => p.system_score),
      points.map((p) => p.system_score_mean),
      points.map((p) => p.belief_reward),
      points.map((p) => p.belief_reward_mean),
    ],
  };
}

export function traces(points, window) {
  const { x, ys } = columns(points);
  return [
    { x, y: ys[0], name: "system score (raw)", mode: "lines", line: { color: rgba(SERIES.system, 0.28), width: 1 }, legendgroup: "sys", showlegend: false, hovertemplate: "%{y:.3f}<extra>system, raw</extra>" },
    { x, y: ys[1], name: `system score (mean ${window})`, mode: "lines", line: { color: SERIES.system, width: 2.2 }, legendgroup: "sys", hovertemplate: "%{y:.3f}<extra>system, mean</extra>" },
    { x, y: ys[2], name: "belief reward (raw)", mode: "lines", line: { color: rgba(SERIES.belief, 0.28), width: 1 }, legendgroup: "bel", showlegend: false, hovertemplate: "%{y:.3f}<extra>belief, raw</extra>" },
    { x, y: ys[3], name: `belief reward (mean ${window})`, mode: "lines", line: { color: SERIES.belief, width: 2.2 }, legendgroup: "bel", hovertemplate: "%{y:.3f}<extra>belief, mean</extra>" },
  ];
}

/**
 * Draw run `runId`'s curve in `el` and keep it growing while the run is active.
 * onUpdate({status, episodes_done, episodes_total, points}) after each poll. Returns stop().
 */
export function liveCurve(el, runId, { onUpdate, window = 20, intervalMs = 1000, height } = {}) {
  let last = null;
  let drawn = false;
  let count = 0;
  const layout = {
    uirevision: `run-${runId}`,
    xaxis: { title: { text: "episode" }, rangemode: "tozero" },
    yaxis: { title: { text: "reward / score" } },
    hovermode: "x unified",
    margin: { l: 56, r: 12, t: 30, b: 44 },
    ...(height ? { height } : {}),
  };
  el.dataset.points = "0";
  return poll(async () => {
    const c = await api.curve(runId, { after: last, window });
    if (!el.isConnected) return false;
    if (!drawn || last === null) {
      if (c.points.length || !drawn) {
        await plot(el, traces(c.points, window), layout);
        drawn = true;
        count = c.points.length;
      }
    } else if (c.points.length) {
      const { x, ys } = columns(c.points);
      await extend(el, { x: [x, x, x, x], y: ys }, [0, 1, 2, 3]);
      count += c.points.length;
    }
    if (c.last_episode !== null && c.last_episode !== undefined) last = c.last_episode;
    el.dataset.points = String(count);
    el.dataset.status = c.status;
    if (onUpdate) onUpdate({ ...c, count });
    return ACTIVE.has(c.status);
  }, intervalMs);
}
