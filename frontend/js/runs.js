// Runs: a sortable, filterable table of every training run; tick several and compare them.
import { api, mapLimit, poll, runDetail } from "./api.js";
import { csvButton } from "./csv.js";
import { card, emptyState, fill, h, icon, statusPill } from "./dom.js";
import { ago, ci, num, pct, stamp } from "./format.js";
import { go, idList, replaceParams } from "./state/url.js";

const ACTIVE = new Set(["queued", "running"]);

export function teamText(config) {
  if (!config) return "";
  const ag = config.team.agents;
  const noisy = ag.filter((a) => a.theta !== null && a.theta !== undefined).length;
  const f = ag.map((a) => a.fire).join("·");
  const r = ag.map((a) => a.rescue).join("·");
  return `${ag.length} agents · F ${f} · R ${r}${noisy ? ` · ${noisy} noisy` : ""}`;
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

const COLUMNS = [
  { key: "id", label: "Run", num: true, value: (r) => r.id },
  { key: "label", label: "Label", value: (r) => r.label || "" },
  { key: "team", label: "Team", value: (r, d) => teamText(d && d.config) },
  { key: "scenario", label: "Scenario", value: (r, d) => scenarioText(d && d.config) },
  { key: "seed", label: "Seed", num: true, value: (r) => r.seed },
  { key: "status", label: "Status", value: (r) => r.status },
  { key: "episodes", label: "Episodes", num: true, value: (r) => r.episodes_done },
  { key: "score", label: "Mean score", num: true, value: (r) => r.summary.mean_score ?? null, title: "mean discounted system score over the evaluation trials, with 95% CI" },
  { key: "failure", label: "Failure", num: true, value: (r) => r.summary.failure_rate ?? null, title: "share of evaluation trials not completed by the deadline" },
  { key: "final", label: "Last 20 ep.", num: true, value: (r) => r.summary.score_last20 ?? null, title: "training system score, mean of the last 20 episodes" },
  { key: "created", label: "Created", value: (r) => r.created_at },
];

export function mount(root, { params }) {
  let runs = [];
  const details = new Map();
  const selected = new Set(idList(params.sel));
  let sort = params.sort || "-id";
  let q = params.q || "";
  let status = params.status || "";
  let preset = params.preset || "";
  const rowSig = new Map();
  const rowEl = new Map();

  const search = h("input", { type: "search", id: "runs-search", placeholder: "label, preset, tag, team…", value: q, style: { width: "240px" } });
  const statusSel = h("select", { id: "runs-status" }, h("option", { value: "" }, "any status"),
    ...["queued", "running", "succeeded", "failed", "cancelled"].map((s) => h("option", { value: s }, s)));
  statusSel.value = status;
  const presetSel = h("select", { id: "runs-preset" }, h("option", { value: "" }, "any preset"));
  const compareBtn = h("button", { type: "button", class: "btn primary", id: "compare-selected" }, icon("compare"), "Compare");
  const clearBtn = h("button", { type: "button", class: "btn ghost", id: "clear-selection" }, "Clear selection");
  const count = h("span", { class: "small muted", id: "runs-count" });

  root.append(h("div", { class: "page-head" },
    h("div", {}, h("h1", {}, "Runs"),
      h("p", {}, "Every training run with its team, scenario, seed and results. Sort by a column, filter, tick the "
        + "runs to set side by side and press Compare.")),
    h("div", { class: "actions" }, clearBtn, compareBtn)));

  const headRow = h("tr", {});
  const allBox = h("input", { type: "checkbox", "aria-label": "Select all shown runs", id: "select-all" });
  const thead = h("thead", {}, headRow);
  const tbody = h("tbody", {});
  const table = h("table", { class: "data", id: "runs-table" }, h("caption", { class: "sr-only" }, "Runs"), thead, tbody);
  const empty = emptyState("No runs match", "Train a team from the Compose page, or change the filters.");

  function paintHead() {
    const [dir, key] = sort.startsWith("-") ? ["descending", sort.slice(1)] : ["ascending", sort];
    fill(headRow, h("th", { class: "c" }, allBox), ...COLUMNS.map((c) => h("th", {
      scope: "col", class: c.num ? "num" : "", "aria-sort": c.key === key ? dir : "none", title: c.title || null,
    }, h("button", { type: "button", class: "sort", dataset: { sort: c.key }, onclick: () => {
      sort = key === c.key ? (sort.startsWith("-") ? c.key : `-${c.key}`) : (c.num ? `-${c.key}` : c.key);
      paintHead();
      render();
      saveUrl();
    } }, c.label))));
  }

  const csv = csvButton(() => ({
    name: "htlab-runs.csv",
    columns: ["id", "label", "preset", "tags", "team", "scenario", "seed", "status", "episodes_done", "episodes_total",
      "mean_score", "score_ci95_low", "score_ci95_high", "failure_rate", "completion_step_mean", "score_last20", "created_at"],
    rows: shown().map((r) => {
      const d = details.get(r.id);
      const s = r.summary || {};
      return {
        ...r, tags: r.tags.join(" "), team: teamText(d && d.config), scenario: scenarioText(d && d.config),
        mean_score: s.mean_score, score_ci95_low: s.score_ci95 ? s.score_ci95[0] : null,
        score_ci95_high: s.score_ci95 ? s.score_ci95[1] : null, failure_rate: s.failure_rate,
        completion_step_mean: s.completion_step_mean, score_last20: s.score_last20,
      };
    }),
  }), "CSV", "Download the runs shown as CSV");

  root.append(card("Runs", {
    id: "runs-card",
    actions: h("div", { class: "row" }, count, csv),
    body: [
      h("div", { class: "row", style: { padding: "10px 14px", borderBottom: "1px solid var(--border)" } },
        h("label", { for: "runs-search", class: "small muted" }, "Filter"), search,
        h("label", { for: "runs-status", class: "sr-only" }, "Status"), statusSel,
        h("label", { for: "runs-preset", class: "sr-only" }, "Preset"), presetSel),
      h("div", { class: "table-wrap", style: { maxHeight: "calc(100vh - 250px)" } }, table),
      empty,
    ],
  }));

  function saveUrl() {
    replaceParams({ q, status, preset, sort: sort === "-id" ? null : sort, sel: [...selected] });
  }

  function shown() {
    const needle = q.trim().toLowerCase();
    const col = COLUMNS.find((c) => c.key === sort.replace(/^-/, "")) || COLUMNS[0];
    const sign = sort.startsWith("-") ? -1 : 1;
    return runs.filter((r) => {
      if (status && r.status !== status) return false;
      if (preset && r.preset !== preset) return false;
      if (!needle) return true;
      const d = details.get(r.id);
      const hay = [`#${r.id}`, r.label, r.preset, ...r.tags, teamText(d && d.config), scenarioText(d && d.config)].join(" ").toLowerCase();
      return needle.split(/\s+/).every((w) => hay.includes(w));
    }).sort((a, b) => {
      const va = col.value(a, details.get(a.id));
      const vb = col.value(b, details.get(b.id));
      if (va === vb) return b.id - a.id;
      if (va === null || va === undefined || va === "") return 1;
      if (vb === null || vb === undefined || vb === "") return -1;
      return (va < vb ? -1 : 1) * sign;
    });
  }

  function rowFor(r) {
    const d = details.get(r.id);
    const s = r.summary || {};
    const box = h("input", { type: "checkbox", checked: selected.has(r.id), "aria-label": `Select run ${r.id}`, dataset: { run: String(r.id) } });
    box.addEventListener("change", () => {
      if (box.checked) selected.add(r.id);
      else selected.delete(r.id);
      rowEl.get(r.id).classList.toggle("selected", box.checked);
      paintSelection();
      saveUrl();
    });
    const tr = h("tr", { dataset: { run: String(r.id) }, class: selected.has(r.id) ? "selected" : "" },
      h("td", { class: "c" }, box),
      h("td", { class: "num" }, h("a", { href: `#/run/${r.id}` }, `#${r.id}`)),
      h("td", {}, h("a", { href: `#/run/${r.id}` }, r.label || "—"),
        r.preset && r.preset !== r.label ? h("div", { class: "small faint" }, r.preset) : null,
        r.tags.length ? h("div", { class: "small faint" }, r.tags.map((t) => `#${t}`).join(" ")) : null),
      h("td", { class: "small" }, d ? teamText(d.config) : h("span", { class: "faint" }, "…")),
      h("td", { class: "small" }, d ? scenarioText(d.config) : ""),
      h("td", { class: "num" }, String(r.seed)),
      h("td", {}, statusPill(r.status)),
      h("td", { class: "num" }, r.episodes_done === r.episodes_total ? String(r.episodes_total) : `${r.episodes_done}/${r.episodes_total}`),
      h("td", { class: "num", title: s.score_ci95 ? `95% CI ${ci(s.score_ci95, 3)}` : "not evaluated" },
        s.mean_score !== undefined ? [num(s.mean_score, 2), h("span", { class: "small faint" }, ` ±${((s.score_ci95[1] - s.score_ci95[0]) / 2).toFixed(2)}`)] : h("span", { class: "faint" }, "—")),
      h("td", { class: "num" }, s.failure_rate !== undefined ? pct(s.failure_rate, 1) : h("span", { class: "faint" }, "—")),
      h("td", { class: "num" }, num(s.score_last20, 2)),
      h("td", { class: "small muted nowrap", title: stamp(r.created_at) }, ago(r.created_at)));
    return tr;
  }

  function render() {
    const list = shown();
    count.textContent = `${list.length} of ${runs.length}`;
    empty.hidden = list.length > 0;
    if (!runs.length) {
      fill(empty, h("strong", {}, "No runs yet"), h("span", {}, "Compose a team and train it, or run a study."),
        h("div", { style: { marginTop: "10px" } }, h("a", { class: "btn primary", href: "#/compose" }, "Compose a team")));
    } else if (!list.length) {
      fill(empty, h("strong", {}, "No runs match"), h("span", {}, "Change or clear the filters."));
    }
    table.hidden = list.length === 0;
    const nodes = list.map((r) => {
      const sig = JSON.stringify([r, details.has(r.id), selected.has(r.id)]);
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
    // reorder without recreating rows
    nodes.forEach((tr, i) => {
      if (tbody.children[i] !== tr) tbody.insertBefore(tr, tbody.children[i] || null);
    });
    while (tbody.children.length > nodes.length) tbody.lastChild.remove();
    paintSelection();
  }

  function paintSelection() {
    const n = selected.size;
    compareBtn.disabled = n < 1;
    compareBtn.lastChild.textContent = n ? `Compare ${n} run${n > 1 ? "s" : ""}` : "Compare";
    clearBtn.hidden = n === 0;
    const ids = shown().map((r) => r.id);
    const sel = ids.filter((id) => selected.has(id)).length;
    allBox.checked = ids.length > 0 && sel === ids.length;
    allBox.indeterminate = sel > 0 && sel < ids.length;
  }

  allBox.addEventListener("change", () => {
    const ids = shown().map((r) => r.id);
    for (const id of ids) {
      if (allBox.checked) selected.add(id);
      else selected.delete(id);
    }
    render();
    saveUrl();
  });
  clearBtn.addEventListener("click", () => {
    selected.clear();
    render();
    saveUrl();
  });
  compareBtn.addEventListener("click", () => go("compare", null, { runs: [...selected].slice(0, 20) }));
  search.addEventListener("input", () => {
    q = search.value;
    render();
    saveUrl();
  });
  statusSel.addEventListener("change", () => {
    status = statusSel.value;
    render();
    saveUrl();
  });
  presetSel.addEventListener("change", () => {
    preset = presetSel.value;
    render();
    saveUrl();
  });

  function paintPresets() {
    const names = [...new Set(runs.map((r) => r.preset).filter(Boolean))].sort();
    const cur = presetSel.value || preset;
    fill(presetSel, h("option", { value: "" }, "any preset"), ...names.map((n) => h("option", { value: n }, n)));
    presetSel.value = names.includes(cur) ? cur : "";
  }

  let fetching = false;
  async function loadDetails() {
    if (fetching) return;
    const need = runs.filter((r) => !details.has(r.id)).map((r) => r.id);
    if (!need.length) return;
    fetching = true;
    try {
      await mapLimit(need, 6, async (id) => {
        try {
          details.set(id, await runDetail(id));
        } catch {
          /* deleted meanwhile */
        }
      });
    } finally {
      fetching = false;
    }
    render();
  }

  paintHead();
  const stop = poll(async () => {
    const res = await api.runs({ limit: 500 });
    runs = res.items;
    paintPresets();
    render();
    loadDetails();
  }, () => (runs.some((r) => ACTIVE.has(r.status)) ? 2000 : 8000));
  return stop;
}
