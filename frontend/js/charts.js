// Plotly wrappers: one theme (read from the CSS custom properties), one palette, helpers for
// bands, CI bars and heatmaps. Every chart keeps `uirevision`, so redrawing it with new data keeps the
// user's zoom; a theme switch restyles every chart on the page in place. A chart is a labelled figure
// (never role="img": plotly draws focusable buttons inside), and its modebar is one keyboard toolbar.
import { h, nextId } from "./dom.js";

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
  // sendChartToCloud would upload the chart to a server outside this one
  modeBarButtonsToRemove: ["select2d", "lasso2d", "autoScale2d", "toggleSpikelines", "sendChartToCloud"],
  toImageButtonOptions: { format: "png", scale: 2 },
};

/** The element a chart is drawn in: a figure named by `label` (what the chart shows; its numbers are in the
 *  card's table or CSV link). */
export function chartBox(label, { id, cls = "", data = null, ...attrs } = {}) {
  const el = h("div", { class: `chart ${cls}`.trim(), id, role: "figure", "aria-label": label, ...attrs });
  if (data) dataOf(el, data);
  return el;
}

/** Point a chart at the control or table holding its numbers (read after the chart's name). */
export function dataOf(chartEl, dataEl) {
  if (!dataEl.id) dataEl.id = nextId("data");
  chartEl.setAttribute("aria-describedby", dataEl.id);
  return chartEl;
}

/** Plotly's modebar as one tab stop (the ARIA toolbar pattern): Tab reaches its first button, the arrow keys
 *  move between buttons, Enter / Space press one; the bar shows while focus is inside (CSS). Plotly may
 *  rebuild the buttons on a redraw, so this runs after every draw. */
export function keyboardModebar(el, label) {
  const bar = el.querySelector(".modebar");
  if (!bar) return;
  bar.setAttribute("role", "toolbar");
  bar.setAttribute("aria-label", `Chart tools${label ? `: ${label}` : ""}`);
  const buttons = [...bar.querySelectorAll(".modebar-btn")];
  if (!buttons.length) return;
  let current = buttons.findIndex((b) => b.tabIndex === 0 && b.dataset.roving === "1");
  if (current < 0) current = 0;
  buttons.forEach((b, i) => {
    b.tabIndex = i === current ? 0 : -1;
    b.dataset.roving = "1";
  });
  if (bar.dataset.keys === "1") return;
  bar.dataset.keys = "1";
  bar.addEventListener("keydown", (e) => {
    const list = [...bar.querySelectorAll(".modebar-btn")];
    const i = list.indexOf(document.activeElement);
    if (i < 0) return;
    const to = { ArrowRight: i + 1, ArrowDown: i + 1, ArrowLeft: i - 1, ArrowUp: i - 1, Home: 0, End: list.length - 1 }[e.key];
    if (to === undefined) return;
    e.preventDefault();
    const j = (to + list.length) % list.length;
    list[i].tabIndex = -1;
    list[j].tabIndex = 0;
    list[j].focus();
  });
}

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
    modebar: { bgcolor: t.surface, color: t.muted, activecolor: t.fg },
  };
  let out = merge(merge(base, layout), colours);
  const axes = Object.keys(out).filter((k) => /^[xy]axis\d*$/.test(k));
  for (const k of axes) out[k] = merge(out[k], axisTheme(t));
  if (out.title && typeof out.title === "object") out = merge(out, { title: { font: { color: t.fg } } });
  return out;
}

/** The heatmaps' colour scale, opaque (so a cell's colour, and the label colour read on it, is known):
 *  from the card's second surface to the accent. */
export function heatScale() {
  const t = theme();
  const lo = hexOf(t.surface2, "#f0f2f5");
  const hi = hexOf(t.accent, "#2a63c9");
  return [[0, lo], [0.5, mix(lo, hi, 0.55)], [1, hi]];
}

function hexOf(c, fallback) {
  return /^#[0-9a-f]{6}$/i.test(c) ? c : fallback;
}

const rgbOf = (hex) => [1, 3, 5].map((i) => Number.parseInt(hex.slice(i, i + 2), 16));

function mix(a, b, w) {
  const [x, y] = [rgbOf(a), rgbOf(b)];
  return `#${x.map((v, i) => Math.round(v + (y[i] - v) * w).toString(16).padStart(2, "0")).join("")}`;
}

function luminance(hex) {
  const lin = (c) => {
    const v = c / 255;
    return v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4;
  };
  const [r, g, b] = rgbOf(hex);
  return 0.2126 * lin(r) + 0.7152 * lin(g) + 0.0722 * lin(b);
}

/** The colour of scale `scale` at u in [0, 1]. */
function scaleAt(scale, u) {
  let k = 1;
  while (k < scale.length - 1 && scale[k][0] < u) k++;
  const [u0, c0] = scale[k - 1];
  const [u1, c1] = scale[k];
  return mix(c0, c1, u1 > u0 ? Math.max(0, Math.min(1, (u - u0) / (u1 - u0))) : 0);
}

/** Black or white, whichever reads better on `hex`: one of them is always at least 4.58:1 (WCAG AA). */
export function inkOn(hex) {
  const l = luminance(hex);
  return (l + 0.05) / 0.05 >= 1.05 / (l + 0.05) ? "#000000" : "#ffffff";
}

function labelColours(trace) {
  const scale = heatScale();
  return trace.customdata.map((u) => (u === null ? "rgba(0,0,0,0)" : inkOn(scaleAt(scale, u))));
}

/** Draw or redraw a chart. Data is replaced; the view (zoom, hidden traces) survives via uirevision. */
export async function plot(el, traces, layout = {}, config = {}) {
  const Plotly = await ready();
  if (!el.isConnected) return;
  const lay = themed({ uirevision: "keep", ...layout });
  await Plotly.react(el, traces, lay, { ...CONFIG, ...config });
  keyboardModebar(el, el.getAttribute("aria-label"));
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
    const data = el.data.map((tr) => {
      if (tr.type === "heatmap" && tr.meta === "themed") return { ...tr, colorscale: heatScale() };
      if (tr.meta === "heatlabels") return { ...tr, textfont: { ...tr.textfont, color: labelColours(tr) } };
      return tr;
    });
    window.Plotly.react(el, data, themed(el.layout), { ...CONFIG, ...(el._context && el._context.displayModeBar === false
      ? { displayModeBar: false } : {}) }).then(() => keyboardModebar(el, el.getAttribute("aria-label")));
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

/** A labelled heatmap of probabilities: the heatmap, and its cell labels as a text trace on top, each label
 *  black or white by the colour of its cell (plotly's own heatmap labels take one grey that mid cells fail). */
export function heatTraces(z, x, y, { zmin = 0, zmax = 1, hover = "from %{y} to %{x}: %{z:.3f}", showscale = true } = {}) {
  const heat = {
    type: "heatmap", z, x, y, zmin, zmax, colorscale: heatScale(), meta: "themed", showscale,
    hovertemplate: `${hover}<extra></extra>`, xgap: 1, ygap: 1,
    colorbar: { thickness: 10, outlinewidth: 0, len: 0.9 },
  };
  const lx = [];
  const ly = [];
  const text = [];
  const u = [];
  z.forEach((row, i) => row.forEach((v, j) => {
    lx.push(x[j]);
    ly.push(y[i]);
    const ok = v !== null && v !== undefined && Number.isFinite(v);
    text.push(ok ? v.toFixed(2) : "");
    u.push(ok ? Math.max(0, Math.min(1, (v - zmin) / (zmax - zmin || 1))) : null);
  }));
  const labels = { type: "scatter", mode: "text", x: lx, y: ly, text, customdata: u, meta: "heatlabels", hoverinfo: "skip",
    showlegend: false, textfont: { size: 11 } };
  labels.textfont.color = labelColours(labels);
  return [heat, labels];
}

document.addEventListener("themechange", retheme);
