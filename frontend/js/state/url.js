// Hash routes: #/<view>[/<arg>][?k=v&...]. View state (compare runs, smoothing, filters) lives in the
// query part so a copied link reopens the same view.

export function parseHash(hash = location.hash) {
  const text = hash.replace(/^#\/?/, "");
  const q = text.indexOf("?");
  const path = q < 0 ? text : text.slice(0, q);
  const query = q < 0 ? "" : text.slice(q + 1);
  const parts = path.split("/").filter(Boolean).map(decodeURIComponent);
  return { view: parts[0] || "compose", arg: parts[1] ?? null, params: Object.fromEntries(new URLSearchParams(query)) };
}

export function buildHash(view, arg = null, params = {}) {
  const qs = new URLSearchParams();
  for (const [k, v] of Object.entries(params || {})) {
    if (v === null || v === undefined || v === "" || (Array.isArray(v) && !v.length)) continue;
    qs.set(k, Array.isArray(v) ? v.join(",") : String(v));
  }
  const query = qs.toString().replace(/%2C/g, ",");
  return `#/${view}${arg !== null && arg !== undefined ? `/${encodeURIComponent(arg)}` : ""}${query ? `?${query}` : ""}`;
}

export function go(view, arg = null, params = {}) {
  location.hash = buildHash(view, arg, params);
}

/** Update the current view's query without a navigation (no hashchange, no history entry). */
export function replaceParams(params) {
  const { view, arg } = parseHash();
  history.replaceState(history.state, "", buildHash(view, arg, params));
}

export function idList(text) {
  return String(text || "").split(",").map((s) => Number.parseInt(s, 10)).filter((n) => Number.isInteger(n) && n > 0);
}
