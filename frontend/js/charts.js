// Plotly wrappers: one theme (read from the CSS custom properties), one palette, helpers for
// bands, CI bars and heatmaps. Every chart keeps `uirevision`, so redrawing it with new data keeps the
// user's zoom; a theme switch restyles every chart on the page in place.

export const PALETTE = ["#4e79a7", "#f28e2b", "#e15759", "#59a14f", "#b07aa1", "#76b7b2", "#edc948", "#ff9da7",
  "#9c755f", "#8cd17d"];
export const SERIES = { system: "#2a9d6f", belief: "#3b6fd8" }; // Fig. 7: belief reward blue, system green

const live = new Set();

export function color(i) {
  return PALETTE[((i % PALETTE.length) + PALETTE.length) % PALETTE.length];
}

export function rgba(hex, alpha) {
  const v = hex.replace("#", "");
  const n = Number.parseInt(v.length === 3 ? v.replace(/./g, "$&$&") : v, 16);
  return `rgba(${(n >> 16) & 255}, ${(n >> 8) & 255}, ${n & 255}, ${alpha})`;
}

function cssVar(name) {
  return getComputedStyle(document.documentElement).getPropertyValue(name).trim();
}

export function ready() {
  if (window.Plotly) return Promise.resolve(window.Plotly);
  return new Promise((resolve, reject) => {
    const t0 = Date.now();
    const wait = () => {
      if (window.Plotly) resolve(window.Plotly);
      else if (Date.now() - t0 > 15000) reject(new Error("plotly.js did not load from /static/plotly.min.js"));
      else setTimeout(wait, 30);
    };
    wait();
  });
}

export const CONFIG = {
  responsive: true,
  displaylogo: false,
  modeBarButtonsToRemove: ["select2d", "lasso2d", "autoScale2d", "toggleSpikelines"],
  toImageButtonOptions: { format: "png", scale: 2 },
};

function axisTheme(t) {
  return {
    gridcolor: t.grid, zerolinecolor: t.zero, linecolor: t.border, tickcolor: t.border,
    tickfont: { color: t.muted }, title: { font: { color: t.muted } },
  };
}

function theme() {
  return {
    fg: cssVar("--fg"), muted: cssVar("--muted"), grid: cssVar("--grid"), zero: cssVar("--zero"),
    border: cssVar("--border-strong"), surface: cssVar("--surface"), surface2: cssVar("--surface-2"),
    accent: cssVar("--accent"), font: cssVar("--font"),
  };
}

function merge(a, b) {
  const out = { ...a };
  for (const [k, v] of Object.entries(b || {})) {
    out[k] = v && typeof v === "object" && !Array.isArray(v) && a && typeof a[k] === "object" && !Array.isArray(a[k])
      ? merge(a[k], v) : v;
  }
  return out;
}

/** The layout with the current theme's colours applied on top (axes included); also used to restyle a
 *  drawn chart's full layout on a theme switch, so the colours always win over what the layout holds. */
export function themed(layout = {}) {
  const t = theme();
  const base = {
    paper_bgcolor: "rgba(0,0,0,0)", plot_bgcolor: "rgba(0,0,0,0)",
    font: { family: t.font, size: 12 },
    margin: { l: 56, r: 16, t: 30, b: 44 },
    colorway: PALETTE,
    legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", font: { size: 11.5 }, bgcolor: "rgba(0,0,0,0)" },
    xaxis: { automargin: true }, yaxis: { automargin: true },
  };
  const colours = {
    font: { color: t.muted, family: t.font },
    legend: { font: { color: t.fg } },
    hoverlabel: { bgcolor: t.surface, bordercolor: t.border, font: { color: t.fg, family: t.font, size: 12 } },
  };
  let out = merge(merge(base, layout), colours);
  const axes = Object.keys(out).filter((k) => /^[xy]axis\d*$/.test(k));
  for (const k of axes) out[k] = merge(out[k], axisTheme(t));
  if (out.title && typeof out.title === "object") out = merge(out, { title: { font: { color: t.fg } } });
  return out;
}

export function heatScale() {
  const t = theme();
  return [[0, t.surface2], [0.5, rgba(hexOf(t.accent), 0.55)], [1, t.accent]];
}

function hexOf(c) {
  return c.startsWith("#") ? c : "#2f6fdf";
}

/** Draw or redraw a chart. Data is replaced; the view (zoom, hidden traces) survives via uirevision. */
export async function plot(el, traces, layout = {}, config = {}) {
  const Plotly = await ready();
  if (!el.isConnected) return;
  const lay = themed({ uirevision: "keep", ...layout });
  await Plotly.react(el, traces, lay, { ...CONFIG, ...config });
  live.add(el);
}

/** Append points to existing traces without touching the user's zoom. */
export async function extend(el, update, indices) {
  const Plotly = await ready();
  if (!el.isConnected || !el.data) return;
  await Plotly.extendTraces(el, update, indices);
}

export function purgeWithin(root) {
  for (const el of [...live]) {
    if (!el.isConnected || root.contains(el)) {
      if (window.Plotly) window.Plotly.purge(el);
      live.delete(el);
    }
  }
}

export function retheme() {
  if (!window.Plotly) return;
  for (const el of [...live]) {
    if (!el.isConnected || !el.data) {
      live.delete(el);
      continue;
    }
    const data = el.data.map((tr) => (tr.type === "heatmap" && tr.meta === "themed" ? { ...tr, colorscale: heatScale() } : tr));
    window.Plotly.react(el, data, themed(el.layout), { ...CONFIG });
  }
}

/** Mean ± std band as two traces (upper edge, then lower edge filled to it). */
export function band(x, m, s, col, { legendgroup, opacity = 0.16, xaxis, yaxis } = {}) {
  const up = m.map((v, i) => (v === null || s[i] === null ? null : v + s[i]));
  const lo = m.map((v, i) => (v === null || s[i] === null ? null : v - s[i]));
  const common = { x, mode: "lines", line: { width: 0, color: col }, hoverinfo: "skip", showlegend: false, legendgroup, xaxis, yaxis };
  return [
    { ...common, y: up, type: "scatter" },
    { ...common, y: lo, type: "scatter", fill: "tonexty", fillcolor: rgba(col, opacity) },
  ];
}

/** error_y for asymmetric [lo, hi] intervals around m. */
export function ciErrors(m, lo, hi, col) {
  return {
    type: "data", symmetric: false, visible: true, thickness: 1.4, width: 5, color: col || cssVar("--muted"),
    array: m.map((v, i) => (v === null || hi[i] === null || hi[i] === undefined ? null : hi[i] - v)),
    arrayminus: m.map((v, i) => (v === null || lo[i] === null || lo[i] === undefined ? null : v - lo[i])),
  };
}

/** A labelled heatmap of probabilities. */
export function heatTrace(z, x, y, { zmin = 0, zmax = 1, hover = "from %{y} to %{x}: %{z:.3f}", showscale = true } = {}) {
  return {
    type: "heatmap", z, x, y, zmin, zmax, colorscale: heatScale(), meta: "themed", showscale,
    texttemplate: "%{z:.2f}", textfont: { size: 11 }, hovertemplate: `${hover}<extra></extra>`, xgap: 1, ygap: 1,
    colorbar: { thickness: 10, outlinewidth: 0, len: 0.9 },
  };
}

document.addEventListener("themechange", retheme);
