// The REST API under /api (see docs/api.md). Every error comes back as ApiError carrying the server's
// one-line message and the dotted field it names, so forms can mark the offending input.

export class ApiError extends Error {
  /** asJob: a valid request beyond the work one request may do; the job kind that computes it. */
  constructor(status, detail, field = null, asJob = null) {
    super(detail);
    this.status = status;
    this.detail = detail;
    this.field = field;
    this.asJob = asJob;
  }
}

// The API token of a server started with --token (docs/reliability.md): taken once from ?token= in the
// page's URL (then removed from it), kept in localStorage, sent as "Authorization: Bearer" with every request,
// and set as a SameSite=Strict cookie so plain CSV links download too (the server takes the cookie for reads
// only). If the server still answers 401, the page asks for the token once.
const TOKEN_KEY = "htlab.token";
let token = null;
let asked = null;

function setToken(t) {
  token = t || null;
  try {
    if (token) localStorage.setItem(TOKEN_KEY, token);
    else localStorage.removeItem(TOKEN_KEY);
  } catch { /* storage may be disabled: the token lasts for this page */ }
  document.cookie = token ? `htlab_token=${encodeURIComponent(token)}; path=/; SameSite=Strict`
    : "htlab_token=; path=/; SameSite=Strict; max-age=0";
}

(function initToken() {
  const url = new URL(location.href);
  let t = url.searchParams.get("token");
  if (t !== null) {
    url.searchParams.delete("token");
    history.replaceState(history.state, "", url.pathname + url.search + url.hash);
  } else {
    try { t = localStorage.getItem(TOKEN_KEY); } catch { t = null; }
  }
  if (t) setToken(t.trim());
})();

function askToken() {
  asked = asked || Promise.resolve().then(() => {
    const t = window.prompt("This htlab server needs its API token (htlab serve --token / HTLAB_TOKEN):");
    if (t && t.trim()) setToken(t.trim());
    return Boolean(t && t.trim());
  });
  return asked;
}

// What a finished run, evaluation or summary returns never changes: the server tags it (ETag) and answers 304
// with no body while the tag we send is current (docs/api.md, "Caching"). The answers it tagged, by path (the
// newest TAGGED_MAX); a poll of something finished then costs the server no body and no statistics.
const tagged = new Map();
const TAGGED_MAX = 64;

async function request(method, path, body, { signal } = {}, retried = false) {
  const opts = { method, headers: { Accept: "application/json" }, signal };
  if (token) opts.headers.Authorization = `Bearer ${token}`;
  const kept = method === "GET" ? tagged.get(path) : undefined;
  if (kept) opts.headers["If-None-Match"] = kept.etag;
  if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  let res;
  try {
    res = await fetch(path, opts);
  } catch (e) {
    if (e.name === "AbortError") throw e;
    throw new ApiError(0, `server unreachable (${e.message})`);
  }
  if (res.status === 401 && !retried && (await askToken())) {
    asked = null;
    return request(method, path, body, { signal }, true);
  }
  if (res.status === 304 && kept) {
    tagged.delete(path);
    tagged.set(path, kept); // the newest last
    return structuredClone(kept.data); // callers may change what they get
  }
  const text = await res.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = null;
  }
  if (!res.ok) {
    const detail = data && typeof data.detail === "string" ? data.detail : `${res.status} ${res.statusText}`;
    throw new ApiError(res.status, detail, data ? data.field ?? null : null, data ? data.as_job ?? null : null);
  }
  const etag = method === "GET" ? res.headers.get("ETag") : null;
  tagged.delete(path);
  if (etag) {
    tagged.set(path, { etag, data: structuredClone(data) });
    if (tagged.size > TAGGED_MAX) tagged.delete(tagged.keys().next().value);
  }
  return data;
}

function qs(params) {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(params || {})) {
    if (v !== null && v !== undefined && v !== "") q.set(k, String(v));
  }
  const s = q.toString().replace(/%2C/g, ",");
  return s ? `?${s}` : "";
}

let presetsPromise = null;

export const api = {
  health: () => request("GET", "/api/health"),
  presets() {
    presetsPromise = presetsPromise || request("GET", "/api/presets").catch((e) => {
      presetsPromise = null;
      throw e;
    });
    return presetsPromise;
  },
  model: (preset) => request("GET", `/api/model${qs({ preset })}`),

  jobs: (params) => request("GET", `/api/jobs${qs(params)}`),
  job: (id) => request("GET", `/api/jobs/${id}`),
  submit: (body) => request("POST", "/api/jobs", body),
  cancel: (id) => request("POST", `/api/jobs/${id}/cancel`),

  runs: (params) => request("GET", `/api/runs${qs(params)}`),
  /** The ids of every run the filters match (at most 10 000): {ids, total, complete}. */
  runIds: (params) => request("GET", `/api/runs/ids${qs(params)}`),
  /** What the runs list's filters can be set to, with counts. */
  runFacets: () => request("GET", "/api/runs/facets"),
  run: (id) => request("GET", `/api/runs/${id}`),
  /** Set a run's tags and/or label: {tags: [...], label: "..."}. */
  editRun: (id, body) => request("PATCH", `/api/runs/${id}`, body),
  deleteRun: (id) => request("DELETE", `/api/runs/${id}`),
  curve: (id, { after = null, window = null } = {}) => request("GET", `/api/runs/${id}/curve${qs({ after, window })}`),
  evaluation: (id, evalId = null) => request("GET", `/api/runs/${id}/evaluation${qs({ eval_id: evalId })}`),
  /** One trial's rows of an evaluation (the team's and each baseline's) with its summary and protocol: the
   *  replay learns the trial count (protocol.trials) without every row. */
  evaluationTrial: (id, trial, evalId = null) => request("GET", `/api/runs/${id}/evaluation${qs({ trial, eval_id: evalId })}`),
  /** One evaluation trial step by step under one policy (the replay view). */
  episode: (id, { trial, policy, evalId = null }) => request("GET", `/api/runs/${id}/episode${qs({ trial, policy, eval_id: evalId })}`),
  /** Curves, groups of seeds and their statistics; group=false: one group per run. */
  compare: (ids, window = null, group = true) => request("GET", `/api/compare${qs({ runs: ids.join(","), window, group: group ? null : "false" })}`),

  studies: () => request("GET", "/api/studies"),
  study: (jobId) => request("GET", `/api/studies/${jobId}`),
  sweep: (jobId) => request("GET", `/api/sweeps/${jobId}`),
  search: (jobId) => request("GET", `/api/searches/${jobId}`),
  /** What a search body would do: admissible compositions counted by the server, the rungs of stage two. */
  searchPreview: (body) => request("POST", "/api/searches/preview", body),
  /** A team's potential (and planner) computed in the request; beyond its bound a 422 with asJob "potential". */
  potential: (body, { signal } = {}) => request("POST", "/api/potential", body, { signal }),
};

/** Server-made CSV files (header row, one row per record, a meaningful file name). */
export const csvUrl = {
  curve: (id, window = null) => `/api/runs/${id}/curve.csv${qs({ window })}`,
  evaluation: (id, evalId = null) => `/api/runs/${id}/evaluation.csv${qs({ eval_id: evalId })}`,
  compare: (ids, window = null, group = true) => `/api/compare.csv${qs({ runs: ids.join(","), window, group: group ? null : "false" })}`,
  compareSummary: (ids, group = true) => `/api/compare.csv${qs({ runs: ids.join(","), group: group ? null : "false", table: "summary" })}`,
  studySummary: (jobId) => `/api/studies/${jobId}/summary.csv`,
  studyClaims: (jobId) => `/api/studies/${jobId}/claims.csv`,
  sweep: (jobId, chart) => `/api/sweeps/${jobId}/${chart}.csv`,
  search: (jobId, table) => `/api/searches/${jobId}/${table}.csv`,
};

/** Run details (config) never change for a run id: cache them for the page's life. */
const runCache = new Map();
export function runDetail(id) {
  if (!runCache.has(id)) {
    const p = api.run(id).catch((e) => {
      runCache.delete(id);
      throw e;
    });
    runCache.set(id, p);
  }
  return runCache.get(id);
}
export function forgetRun(id) {
  runCache.delete(id);
}

/** Run `fn` over `items` with at most `limit` in flight. */
export async function mapLimit(items, limit, fn) {
  const out = new Array(items.length);
  let next = 0;
  async function worker() {
    while (next < items.length) {
      const i = next++;
      out[i] = await fn(items[i], i);
    }
  }
  await Promise.all(Array.from({ length: Math.min(limit, items.length) }, worker));
  return out;
}

/** Call `fn` now and then every `ms` (or `ms()`), until it returns false or stop() is called.
 *  Skips ticks while the tab is hidden. */
export function poll(fn, ms) {
  let stopped = false;
  let timer = null;
  async function tick() {
    if (stopped) return;
    let again = true;
    if (!document.hidden) {
      try {
        again = (await fn()) !== false;
      } catch (e) {
        if (e && e.name !== "AbortError") console.warn("poll:", e.message || e);
      }
    }
    if (!stopped && again) timer = setTimeout(tick, typeof ms === "function" ? ms() : ms);
  }
  tick();
  return () => {
    stopped = true;
    clearTimeout(timer);
  };
}
