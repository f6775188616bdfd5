// Runs: one page of the runs the server filters and sorts (GET /api/runs: each run's team and scenario in
// short form, seed, status and evaluation score in one request); filters, sort and page live in the URL, so a
// copied link reopens the same list. Tick runs on any page and compare them.
import { api, poll } from "./api.js";
import { csvButton } from "./csv.js";
import { card, emptyState, fill, h, icon, statusPill } from "./dom.js";
import { ago, ci, num, pct, stamp } from "./format.js";
import { go, idList, replaceParams } from "./state/url.js";

const ACTIVE = new Set(["queued", "running"]);
const STATUSES = ["queued", "running", "succeeded", "failed", "cancelled"];
const PAGE_SIZES = [25, 50, 100, 200];
const COMPARE_MAX = 20; // what the compare view takes
const FILTERS = ["q", "preset", "team", "scenario", "tag", "status"];

/** A full config's team in short form, as the server's `team.text` of a listed run (server/api/present.py):
 *  sensing and comm only where some agent's differs from 2. */
export function teamText(config) {
  if (!config) return "";
  const ag = config.team.agents;
  const noisy = ag.filter((a) => a.theta !== null && a.theta !== undefined).length;
  const col = (k) => ag.map((a) => a[k]).join("·");
  const bits = [`${ag.length} agent${ag.length === 1 ? "" : "s"}`, `F ${col("fire")}`, `R ${col("rescue")}`,
    ...["sensing", "comm"].filter((k) => ag.some((a) => a[k] !== 2)).map((k) => `${k[0].toUpperCase()} ${col(k)}`)];
  return [...bits, ...(noisy ? [`${noisy} noisy`] : [])].join(" · ");
}

export function scenarioText(config) {
  if (!config) return "";
  const s = config.scenario;
  const bits = [`${s.houses} houses${s.auxiliary ? ` (${s.auxiliary} aux)` : ""}`, `T ${s.horizon}`];
  if (s.initial === "heavy") bits.push("heavy");
  if (s.sudden_event) bits.push(`event @${s.sudden_event}`);
  if (s.deadline) bits.push(`deadline ${s.deadline}`);
  return bits.join(" · ");
}

// `sort`: the server's sort key (GET /api/runs ?sort=); numeric columns sort descending on the first click.
const COLUMNS = [
  { sort: "id", label: "Run", num: true },
  { sort: "label", label: "Label" },
  { sort: "team", label: "Team" },
  { sort: "scenario", label: "Scenario" },
  { sort: "seed", label: "Seed", num: true },
  { sort: "status", label: "Status" },
  { sort: "episodes", label: "Episodes", num: true },
  { sort: "score", label: "Mean score", num: true, title: "mean discounted system score over the evaluation trials, with 95% CI" },
  { sort: "failure_rate", label: "Failure", num: true, title: "share of evaluation trials not completed by the deadline" },
  { sort: "final_score", label: "Last 20 ep.", num: true, title: "training system score, mean of the last 20 episodes" },
  { sort: "created_at", label: "Created" },
];

function option(value, text, current) {
  return h("option", { value, selected: value === current }, text);
}

export function mount(root, { params }) {
  const f = Object.fromEntries(FILTERS.map((k) => [k, params[k] || ""]));
  let sort = COLUMNS.some((c) => c.sort === String(params.sort || "").replace(/^-/, "")) ? params.sort : "-id";
  let size = PAGE_SIZES.includes(Number(params.size)) ? Number(params.size) : 50;
  let page = Math.max(1, Number.parseInt(params.page, 10) || 1);
  const selected = new Set(idList(params.sel));
  let allMatched = null; // the last "select every match": {sig: the filters it matched, ids, complete}
  let res = null; // the last page: {items, total, limit, offset}
  let facets = null;
  const rowSig = new Map();
  const rowEl = new Map();

  const search = h("input", { type: "search", id: "runs-search", placeholder: "label or preset…", value: f.q, maxlength: 64, style: { width: "200px" } });
  const selects = {
    preset: h("select", { id: "runs-preset" }), team: h("select", { id: "runs-team" }),
    scenario: h("select", { id: "runs-scenario" }), tag: h("select", { id: "runs-tag" }),
    status: h("select", { id: "runs-status" }),
  };
  const sizeSel = h("select", { id: "runs-size" }, ...PAGE_SIZES.map((n) => option(String(n), `${n} per page`, String(size))));
  const prevBtn = h("button", { type: "button", class: "btn sm", id: "runs-prev" }, "Previous");
  const nextBtn = h("button", { type: "button", class: "btn sm", id: "runs-next" }, "Next");
  const pageText = h("span", { class: "small muted", id: "runs-page", "aria-live": "polite" });
  const compareBtn = h("button", { type: "button", class: "btn primary", id: "compare-selected" }, icon("compare"), "Compare");
  const clearBtn = h("button", { type: "button", class: "btn ghost", id: "clear-selection" }, "Clear selection");
  const resetBtn = h("button", { type: "button", class: "btn sm ghost", id: "runs-reset" }, "Clear filters");
  const count = h("span", { class: "small muted", id: "runs-count" });

  root.append(h("div", { class: "page-head" },
    h("div", {}, h("h1", {}, "Runs"),
      h("p", {}, "Every training run with its team, scenario, seed and results. Filter, sort by a column, tick the "
        + "runs to set side by side (on any page) and press Compare. The link keeps the filters.")),
    h("div", { class: "actions" }, clearBtn, compareBtn)));

  const headRow = h("tr", {});
  const allBox = h("input", { type: "checkbox", "aria-label": "Select all runs on this page", id: "select-all",
    title: "Tick every run on this page (the bar above the table also ticks every run that matches)" });
  // "Select all" says what it ticks: the runs on this page, or every run that matches the filters (on every page)
  const selText = h("span", { class: "small", id: "runs-selection-text" });
  const pageSelBtn = h("button", { type: "button", class: "btn sm ghost", id: "select-page" }, "Select this page");
  const allSelBtn = h("button", { type: "button", class: "btn sm ghost", id: "select-matches" }, "Select every match");
  const selBar = h("div", { class: "row runs-selection", id: "runs-selection", role: "group", "aria-label": "Selection" },
    selText, pageSelBtn, allSelBtn);
  const errorBox = h("div", { id: "runs-error", role: "alert" });
  const tbody = h("tbody", {});
  const table = h("table", { class: "data", id: "runs-table" }, h("caption", { class: "sr-only" }, "Runs"), h("thead", {}, headRow), tbody);
  const empty = emptyState("No runs match", "Change or clear the filters.");
  empty.hidden = true;

  // The header is built once (a sort button keeps its focus); aria-sort tells the order of the rows shown,
  // so it changes when the server's sorted page arrives, not on the click.
  const heads = COLUMNS.map((c) => h("th", { scope: "col", class: c.num ? "num" : "", "aria-sort": "none", title: c.title || null },
    h("button", { type: "button", class: "sort", dataset: { sort: c.sort }, onclick: () => {
      const key = sort.replace(/^-/, "");
      sort = key === c.sort ? (sort.startsWith("-") ? c.sort : `-${c.sort}`) : (c.num ? `-${c.sort}` : c.sort);
      page = 1;
      changed();
    } }, c.label)));
  fill(headRow, h("th", { class: "c" }, allBox), ...heads);
  function paintSort(shown) {
    const [dir, key] = shown.startsWith("-") ? ["descending", shown.slice(1)] : ["ascending", shown];
    COLUMNS.forEach((c, i) => heads[i].setAttribute("aria-sort", c.sort === key ? dir : "none"));
  }

  const csv = csvButton(() => ({
    name: "htlab-runs.csv",
    columns: ["id", "label", "preset", "tags", "team", "team_key", "scenario", "scenario_key", "seed", "reward", "status",
      "episodes_done", "episodes_total", "mean_score", "score_ci95_low", "score_ci95_high", "failure_rate",
      "completion_step_mean", "score_last20", "job_id", "created_at"],
    rows: (res ? res.items : []).map((r) => {
      const e = r.evaluation || {};
      return {
        ...r, tags: r.tags.join(" "), team: r.team.text, team_key: r.team.key, scenario: `${r.scenario.name} · ${r.scenario.text}`,
        scenario_key: r.scenario.key, mean_score: e.score, score_ci95_low: e.ci95 ? e.ci95[0] : null,
        score_ci95_high: e.ci95 ? e.ci95[1] : null, failure_rate: e.failure_rate, completion_step_mean: e.completion_step_mean,
        score_last20: r.summary.score_last20,
      };
    }),
  }), "CSV", "Download the runs on this page as CSV");

  const field = (id, text, el) => h("div", { class: "field runs-filter" }, h("label", { for: id }, text), el);
  root.append(card("Runs", {
    id: "runs-card",
    actions: h("div", { class: "row" }, count, csv),
    body: [
      h("div", { class: "row runs-filters", role: "search", "aria-label": "Filter runs" },
        field("runs-search", "Search", search), field("runs-team", "Team", selects.team),
        field("runs-preset", "Preset", selects.preset), field("runs-scenario", "Scenario", selects.scenario),
        field("runs-tag", "Tag", selects.tag), field("runs-status", "Status", selects.status), resetBtn),
      errorBox, selBar,
      h("div", { class: "table-wrap", style: { maxHeight: "calc(100vh - 300px)" } }, table),
      empty,
      h("nav", { class: "row runs-pager", "aria-label": "Pages of runs" }, prevBtn, pageText, nextBtn, h("label", { for: "runs-size", class: "sr-only" }, "Runs per page"), sizeSel),
    ],
  }));

  function saveUrl() {
    replaceParams({ ...f, sort: sort === "-id" ? null : sort, page: page > 1 ? page : null, size: size === 50 ? null : size, sel: [...selected] });
  }

  let filterSig = null;
  function paintFilters() {
    const sig = JSON.stringify([facets, f]);
    if (sig === filterSig) return; // a poll that changed nothing leaves an open menu alone
    filterSig = sig;
    const n = (x) => ` (${x.count})`;
    // a value from a shared link stays selectable even when no run carries it (any more)
    const keep = (list, k) => (f[k] && !list.some((x) => x.key === f[k]) ? [option(f[k], f[k], f[k])] : []);
    const fc = facets || { teams: [], scenarios: [], presets: [], tags: [], statuses: [] };
    fill(selects.team, option("", "any team", f.team), ...keep(fc.teams, "team"), ...fc.teams.map((t) => option(t.key, t.text + n(t), f.team)));
    fill(selects.preset, option("", "any preset", f.preset), ...keep(fc.presets, "preset"), ...fc.presets.map((p) => option(p.key, p.key + n(p), f.preset)));
    const names = new Map();
    for (const s of fc.scenarios) names.set(s.name, (names.get(s.name) || 0) + s.count);
    const scen = [...names].filter(([name]) => fc.scenarios.filter((s) => s.name === name).length > 1)
      .map(([name, c]) => option(name, `${name}, every size (${c})`, f.scenario));
    const known = [...names.keys(), ...fc.scenarios.map((s) => s.key)];
    fill(selects.scenario, option("", "any scenario", f.scenario), ...(f.scenario && !known.includes(f.scenario) ? [option(f.scenario, f.scenario, f.scenario)] : []),
      ...scen, ...fc.scenarios.map((s) => option(s.key, s.key.replace(/:/g, " · ") + n(s), f.scenario)));
    fill(selects.tag, option("", "any tag", f.tag), ...keep(fc.tags, "tag"), ...fc.tags.map((t) => option(t.key, `#${t.key}${n(t)}`, f.tag)));
    const counts = Object.fromEntries(fc.statuses.map((s) => [s.key, s.count]));
    fill(selects.status, option("", "any status", f.status), ...STATUSES.map((s) => option(s, `${s} (${counts[s] || 0})`, f.status)));
    resetBtn.hidden = !FILTERS.some((k) => f[k]);
  }

  function rowFor(r) {
    const e = r.evaluation;
    const box = h("input", { type: "checkbox", checked: selected.has(r.id), "aria-label": `Select run ${r.id}`, dataset: { run: String(r.id) } });
    box.addEventListener("change", () => {
      if (box.checked) selected.add(r.id);
      else selected.delete(r.id);
      rowEl.get(r.id).classList.toggle("selected", box.checked);
      paintSelection();
      saveUrl();
    });
    const half = e && e.ci95 && e.ci95[0] !== null ? ` ±${((e.ci95[1] - e.ci95[0]) / 2).toFixed(2)}` : "";
    return h("tr", { dataset: { run: String(r.id) }, class: selected.has(r.id) ? "selected" : "" },
      h("td", { class: "c" }, box),
      h("td", { class: "num" }, h("a", { href: `#/run/${r.id}` }, `#${r.id}`)),
      h("td", {}, h("a", { href: `#/run/${r.id}` }, r.label || "—"),
        r.preset && r.preset !== r.label ? h("div", { class: "small faint" }, r.preset) : null,
        r.tags.length ? h("div", { class: "small faint tags" }, r.tags.map((t) => `#${t}`).join(" ")) : null),
      h("td", { class: "small", title: r.team.key }, r.team.text),
      h("td", { class: "small", title: r.scenario.key }, `${r.scenario.name} · ${r.scenario.text}`),
      h("td", { class: "num" }, String(r.seed)),
      h("td", {}, statusPill(r.status)),
      h("td", { class: "num" }, r.episodes_done === r.episodes_total ? String(r.episodes_total) : `${r.episodes_done}/${r.episodes_total}`),
      h("td", { class: "num", title: e ? `95% CI ${ci(e.ci95, 3)}, ${e.trials} trials` : "not evaluated" },
        e ? [num(e.score, 2), h("span", { class: "small faint" }, half)] : h("span", { class: "faint" }, "—")),
      h("td", { class: "num" }, e ? pct(e.failure_rate, 1) : h("span", { class: "faint" }, "—")),
      h("td", { class: "num" }, num(r.summary.score_last20, 2)),
      h("td", { class: "small muted nowrap", title: stamp(r.created_at) }, ago(r.created_at)));
  }

  function render() {
    const list = res ? res.items : [];
    const total = res ? res.total : 0;
    const pages = Math.max(1, Math.ceil(total / size));
    const first = total ? (page - 1) * size + 1 : 0;
    const say = (el, text) => { if (el.textContent !== text) el.textContent = text; }; // a live region speaks changes only
    say(count, `${first}–${first ? first + list.length - 1 : 0} of ${total}`);
    say(pageText, `Page ${page} of ${pages}`);
    prevBtn.disabled = page <= 1;
    nextBtn.disabled = page >= pages;
    empty.hidden = list.length > 0 || !res;
    if (res && !total && !FILTERS.some((k) => f[k])) {
      fill(empty, h("strong", {}, "No runs yet"), h("span", {}, "Compose a team and train it, or run a study."),
        h("div", { style: { marginTop: "10px" } }, h("a", { class: "btn primary", href: "#/compose" }, "Compose a team")));
    } else {
      fill(empty, h("strong", {}, "No runs match"), h("span", {}, "Change or clear the filters."));
    }
    table.hidden = list.length === 0;
    if (res) paintSort(res.sort);
    const nodes = list.map((r) => {
      const sig = JSON.stringify([r, selected.has(r.id)]);
      if (rowSig.get(r.id) !== sig || !rowEl.has(r.id)) {
        const old = rowEl.get(r.id);
        const tr = rowFor(r);
        const hadFocus = old && old.contains(document.activeElement);
        if (old) old.replaceWith(tr);
        rowEl.set(r.id, tr);
        rowSig.set(r.id, sig);
        if (hadFocus) tr.querySelector("input").focus();
      }
      return rowEl.get(r.id);
    });
    nodes.forEach((tr, i) => { // reorder without recreating rows
      if (tbody.children[i] !== tr) tbody.insertBefore(tr, tbody.children[i] || null);
    });
    while (tbody.children.length > nodes.length) tbody.lastChild.remove();
    paintSelection();
  }

  function paintSelection() {
    const n = selected.size;
    compareBtn.disabled = n < 1 || n > COMPARE_MAX;
    compareBtn.title = n > COMPARE_MAX ? `Compare takes at most ${COMPARE_MAX} runs` : "";
    compareBtn.lastChild.textContent = n ? `Compare ${n} run${n > 1 ? "s" : ""}` : "Compare";
    clearBtn.hidden = n === 0;
    const ids = res ? res.items.map((r) => r.id) : [];
    const sel = ids.filter((id) => selected.has(id)).length;
    allBox.checked = ids.length > 0 && sel === ids.length;
    allBox.indeterminate = sel > 0 && sel < ids.length;
    const total = res ? res.total : 0;
    const pageAll = ids.length > 0 && sel === ids.length;
    const every = allMatched && allMatched.sig === matchSig() && allMatched.ids.every((id) => selected.has(id));
    let text = n ? `${n} run${n === 1 ? "" : "s"} selected` : "No runs selected";
    if (every) text = allMatched.complete ? `All ${total.toLocaleString()} runs that match are selected`
      : `The newest ${allMatched.ids.length.toLocaleString()} of ${total.toLocaleString()} runs that match are selected (at most ${allMatched.ids.length.toLocaleString()} at once)`;
    else if (pageAll) text = `All ${ids.length} runs on this page are selected${total > ids.length ? `; ${total.toLocaleString()} match` : ""}`;
    else if (n && sel < n) text += ` (${sel} on this page)`;
    if (selText.textContent !== `${text}.`) selText.textContent = `${text}.`;
    pageSelBtn.textContent = `Select this page (${ids.length})`;
    pageSelBtn.disabled = !ids.length || pageAll;
    allSelBtn.textContent = `Select every match (${total.toLocaleString()}, all pages)`;
    allSelBtn.disabled = !total || every;
    selBar.hidden = !res || !total;
  }

  // "every match": the ids of every run the filters select, from the server (GET /api/runs/ids), in one request
  const matchSig = () => JSON.stringify(f);
  async function selectEveryMatch() {
    allSelBtn.disabled = true;
    try {
      const got = await api.runIds({ ...f });
      for (const id of got.ids) selected.add(id);
      allMatched = { sig: matchSig(), ids: got.ids, complete: got.complete };
      fill(errorBox);
    } catch (e) {
      fill(errorBox, h("p", { class: "notice err" }, `Could not select every match: ${e.detail || e.message}`));
    }
    render();
    saveUrl();
  }

  // The last request wins: a slow answer to an older filter never paints over a newer one.
  // A failed load is an error notice above the table (the last good page stays), cleared by the next good one.
  let seq = 0;
  async function load() {
    const mine = ++seq;
    const query = { ...f, sort, limit: size, offset: (page - 1) * size };
    let fresh;
    let fc;
    try {
      [fresh, fc] = await Promise.all([api.runs(query), api.runFacets()]);
    } catch (e) {
      if (mine !== seq || e.name === "AbortError") return;
      fill(errorBox, h("p", { class: "notice err" }, `Could not load the runs: ${e.detail || e.message}. Trying again…`));
      return;
    }
    if (mine !== seq) return;
    if (errorBox.textContent.startsWith("Could not load the runs")) fill(errorBox);
    if (!fresh.items.length && fresh.total && page > 1) { // the page ran past the end (runs deleted, a filter)
      page = Math.max(1, Math.ceil(fresh.total / size));
      saveUrl();
      await load();
      return;
    }
    res = { ...fresh, sort: query.sort };
    facets = fc;
    paintFilters();
    render();
  }

  let timer = null;
  function changed({ now = true } = {}) {
    saveUrl();
    clearTimeout(timer);
    timer = setTimeout(load, now ? 0 : 250);
  }

  allBox.addEventListener("change", () => {
    for (const r of res ? res.items : []) {
      if (allBox.checked) selected.add(r.id);
      else selected.delete(r.id);
    }
    render();
    saveUrl();
  });
  pageSelBtn.addEventListener("click", () => {
    for (const r of res ? res.items : []) selected.add(r.id);
    render();
    saveUrl();
  });
  allSelBtn.addEventListener("click", selectEveryMatch);
  clearBtn.addEventListener("click", () => {
    selected.clear();
    allMatched = null;
    render();
    saveUrl();
  });
  compareBtn.addEventListener("click", () => go("compare", null, { runs: [...selected].slice(0, COMPARE_MAX) }));
  search.addEventListener("input", () => {
    f.q = search.value.trim();
    page = 1;
    changed({ now: false });
  });
  for (const [k, sel] of Object.entries(selects)) {
    sel.addEventListener("change", () => {
      f[k] = sel.value;
      page = 1;
      changed();
    });
  }
  resetBtn.addEventListener("click", () => {
    for (const k of FILTERS) f[k] = "";
    search.value = "";
    page = 1;
    changed();
  });
  sizeSel.addEventListener("change", () => {
    size = Number(sizeSel.value);
    page = 1;
    changed();
  });
  prevBtn.addEventListener("click", () => {
    page = Math.max(1, page - 1);
    changed();
  });
  nextBtn.addEventListener("click", () => {
    page += 1;
    changed();
  });

  paintSort(sort);
  paintFilters();
  const stop = poll(load, () => (res && res.items.some((r) => ACTIVE.has(r.status)) ? 2000 : 8000));
  return () => {
    stop();
    clearTimeout(timer);
  };
}
