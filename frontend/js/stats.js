// Small statistics used by the charts: trailing rolling mean (the server's definition), mean / std across
// seeds, confidence intervals of pooled trials.

/** Trailing mean over the last `w` values (fewer at the start); nulls are skipped. */
export function rolling(values, w) {
  const out = new Array(values.length);
  let sum = 0;
  let n = 0;
  const win = [];
  for (let i = 0; i < values.length; i++) {
    const v = values[i];
    win.push(v);
    if (v !== null && v !== undefined) { sum += v; n += 1; }
    if (win.length > w) {
      const old = win.shift();
      if (old !== null && old !== undefined) { sum -= old; n -= 1; }
    }
    out[i] = n ? sum / n : null;
  }
  return out;
}

/** Trailing population std over the last `w` values (the server's `rolling` std); nulls are skipped. */
export function rollingStd(values, w) {
  const out = new Array(values.length);
  for (let i = 0; i < values.length; i++) {
    const win = values.slice(Math.max(0, i - w + 1), i + 1).filter((v) => v !== null && v !== undefined);
    if (!win.length) {
      out[i] = null;
      continue;
    }
    const m = win.reduce((a, b) => a + b, 0) / win.length;
    out[i] = Math.sqrt(Math.max(0, win.reduce((a, b) => a + (b - m) ** 2, 0) / win.length));
  }
  return out;
}

export function mean(xs) {
  const v = xs.filter((x) => x !== null && x !== undefined && Number.isFinite(x));
  return v.length ? v.reduce((a, b) => a + b, 0) / v.length : null;
}

export function std(xs) {
  const v = xs.filter((x) => x !== null && x !== undefined && Number.isFinite(x));
  if (v.length < 2) return v.length ? 0 : null;
  const m = mean(v);
  return Math.sqrt(v.reduce((a, b) => a + (b - m) ** 2, 0) / (v.length - 1));
}

/** Per index: mean and sample std across several aligned series (nulls skipped). */
export function acrossSeries(series) {
  const len = Math.max(0, ...series.map((s) => s.length));
  const m = new Array(len);
  const s = new Array(len);
  for (let i = 0; i < len; i++) {
    const col = series.map((x) => x[i]);
    m[i] = mean(col);
    s[i] = std(col);
  }
  return { mean: m, std: s };
}

/** Mean with a normal-approximation 95% CI. */
export function meanCI(xs) {
  const v = xs.filter((x) => x !== null && x !== undefined && Number.isFinite(x));
  if (!v.length) return { mean: null, lo: null, hi: null, n: 0 };
  const m = mean(v);
  const half = v.length > 1 ? 1.96 * std(v) / Math.sqrt(v.length) : 0;
  return { mean: m, lo: m - half, hi: m + half, n: v.length };
}

/** A proportion with a Wilson 95% CI. */
export function proportionCI(k, n) {
  if (!n) return { p: null, lo: null, hi: null };
  const z = 1.96;
  const p = k / n;
  const d = 1 + (z * z) / n;
  const c = (p + (z * z) / (2 * n)) / d;
  const half = (z * Math.sqrt((p * (1 - p)) / n + (z * z) / (4 * n * n))) / d;
  return { p, lo: Math.max(0, c - half), hi: Math.min(1, c + half) };
}

/** Stable JSON (sorted keys), for grouping identical configurations. */
export function stableKey(obj) {
  if (Array.isArray(obj)) return `[${obj.map(stableKey).join(",")}]`;
  if (obj && typeof obj === "object") {
    return `{${Object.keys(obj).sort().map((k) => `${JSON.stringify(k)}:${stableKey(obj[k])}`).join(",")}}`;
  }
  return JSON.stringify(obj);
}
