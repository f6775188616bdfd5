// Jobs: every train / evaluate / study job with a live progress bar, elapsed time, time left and a
// cancel button; the selected job's learning curve grows live below the list. Screen readers hear a job
// start and finish, and the watched job's progress by quarters (a polite live region), not every tick.
import { api, csvUrl, poll } from "./api.js";
import { chartBox, dataOf } from "./charts.js";
import { csvButton, csvLink } from "./csv.js";
import { announce, card, emptyState, fill, h, icon, statusPill, toast } from "./dom.js";
import { ago, duration, pct, stamp } from "./format.js";
import { liveCurve } from "./livecurve.js";
import { replaceParams } from "./state/url.js";

const ACTIVE = new Set(["queued", "running"]);
const FILTERS = { all: () => true, active: (j) => ACTIVE.has(j.status), finished: (j) => !ACTIVE.has(j.status) };

export function subject(job) {
  const r = job.request || {};
  if (job.kind === "study") return r.study ? `${r.study}${r.quick ? " (quick)" : ""}` : r.name || "custom study";
  if (job.kind === "evaluate") return `run #${r.run_id ?? job.run_id}`;
  if (job.kind === "sweep") return `${r.name || r.preset || "sweep"}: ${(r.vary || []).map((v) => v.field).join(" × ")}`;
  if (job.kind === "search") return `design search: ${r.team_size} agents, ${Object.keys(r.ranges || { fire: 0, rescue: 0 }).join(" and ")} varied`;
  if (job.kind === "potential") return `potential of ${r.preset || (r.config && r.config.team && r.config.team.name) || "a team"}`;
  const team = r.label || r.preset || (r.config && r.config.team && r.config.team.name) || "custom";
  const seed = r.seed ?? (r.config ? r.config.seed : undefined);
  return seed !== undefined && seed !== null ? `${team} · seed ${seed}` : team;
}

function progressText(job) {
  if (job.status === "queued") return "waiting for a worker";
  const ep = job.episodes_total ? `${job.episodes_done}/${job.episodes_total} ep` : "";
  const ph = job.phase && job.status === "running" ? job.phase : "";
  return [pct(job.progress), ep, ph].filter(Boolean).join(" · ");
}

/** What to announce about the jobs since the last poll: starts and ends of any job, and quarters of the
 *  watched one. `seen` maps job id -> {status, quarter} and is updated. */
export function progressNews(jobs, seen, watched) {
  const news = [];
  const first = seen.size === 0;
  for (const j of jobs) {
    const quarter = Math.floor(4 * (j.progress || 0));
    const was = seen.get(j.id);
    seen.set(j.id, { status: j.status, quarter });
    if (first || !was) continue; // the page's first look, or a job that just appeared: shown, not announced
    if (was.status !== j.status) {
      news.push(`Job ${j.id} ${j.status}${j.status === "failed" && j.error ? `: ${j.error.slice(0, 80)}` : ""}`);
    } else if (j.id === watched && j.status === "running" && quarter > was.quarter && quarter < 4) {
      news.push(`Job ${j.id}: ${25 * quarter}% done`);
    }
  }
  return news;
}

export function mount(root, { params }) {
  let filter = FILTERS[params.filter] ? params.filter : "all";
  let selected = params.job ? Number(params.job) : null;
  let jobs = [];
  let stopCurve = null;
  let detailFor = null;
  const rows = new Map();

  const filterSeg = h("div", { class: "seg", role: "radiogroup", "aria-label": "Show jobs" },
    ...Object.keys(FILTERS).map((f) => {
      const r = h("input", { type: "radio", name: "job-filter", value: f, checked: f === filter });
      r.addEventListener("change", () => {
        filter = f;
        replaceParams({ filter: f === "all" ? null : f, job: selected });
        render();
      });
      return h("label", {}, r, f);
    }));

  root.append(h("div", { class: "page-head" },
    h("div", {}, h("h1", {}, "Jobs"),
      h("p", {}, "Training, evaluation and study jobs run in worker processes. Progress updates live; a running "
        + "job can be cancelled and stops within seconds. Select a job to watch its learning curve grow.")),
    h("div", { class: "actions" }, filterSeg)));

  const tbody = h("tbody", {});
  const table = h("table", { class: "data", id: "jobs-table" },
    h("caption", { class: "sr-only" }, "Jobs, newest first"),
    h("thead", {}, h("tr", {},
      ...["Job", "Kind", "Subject", "Status", "Progress", "Elapsed", "Time left", "Created"].map((t, i) =>
        h("th", { scope: "col", class: [5, 6].includes(i) ? "num" : "" }, t)),
      h("th", { scope: "col" }, h("span", { class: "sr-only" }, "Actions")))),
    tbody);
  const empty = emptyState("No jobs yet", "Compose a team and press Train, or launch a study.",
    h("div", { style: { marginTop: "10px" } }, h("a", { class: "btn primary", href: "#/compose" }, "Compose a team")));
  const tableCsv = csvButton(() => ({
    name: "htlab-jobs.csv",
    columns: ["id", "kind", "subject", "status", "progress", "episodes_done", "episodes_total", "elapsed_s", "eta_s",
      "run_ids", "created_at", "started_at", "finished_at", "error"],
    rows: jobs.map((j) => ({ ...j, subject: subject(j), elapsed_s: j.elapsed, eta_s: j.eta, run_ids: j.run_ids.join(" ") })),
  }));
  const listCard = card("All jobs", { id: "jobs-card", actions: tableCsv,
    body: h("div", { class: "card-b flush" }, h("div", { class: "table-wrap", style: { maxHeight: "360px" } }, table), empty) });
  const detail = h("div", { id: "job-detail" });
  root.append(h("div", { class: "stack" }, listCard, detail));

  function select(id) {
    selected = id;
    replaceParams({ filter: filter === "all" ? null : filter, job: id });
    for (const [jid, tr] of rows) markSelected(tr, jid === id);
    renderDetail(true);
  }

  function actionsFor(job) {
    const out = [];
    if (ACTIVE.has(job.status) && !job.cancel_requested) {
      out.push(h("button", {
        type: "button", class: "btn sm danger", "aria-label": `Cancel job ${job.id}`, dataset: { action: "cancel" },
        onclick: async (ev) => {
          ev.stopPropagation();
          try {
            const j = await api.cancel(job.id);
            toast(`Cancel requested for job #${j.id}`);
            refresh();
          } catch (e) {
            toast(e.message, "err");
          }
        },
      }, icon("stop"), "Cancel"));
    } else if (job.cancel_requested && ACTIVE.has(job.status)) {
      out.push(h("span", { class: "small muted" }, "cancelling…"));
    }
    if (job.kind === "sweep" || job.kind === "search") {
      out.push(h("a", { class: "btn sm ghost", href: `#/${job.kind}/${job.id}`, onclick: (e) => e.stopPropagation() }, "Results"));
    } else if (job.kind === "study") {
      out.push(h("a", { class: "btn sm ghost", href: `#/studies?job=${job.id}`, onclick: (e) => e.stopPropagation() }, "Results"));
    } else if (job.run_id) {
      out.push(h("a", { class: "btn sm ghost", href: `#/run/${job.run_id}`, onclick: (e) => e.stopPropagation() }, `Run #${job.run_id}`));
    }
    return out;
  }

  function markSelected(tr, on) {
    tr.classList.toggle("selected", on);
    const b = tr.querySelector("button.linkish");
    if (b) b.setAttribute("aria-pressed", on ? "true" : "false");
  }

  function fillRow(tr, job) {
    const key = `${job.status}|${job.cancel_requested}`;
    const bar = h("div", { class: `progress ${job.status}`, role: "progressbar", "aria-valuemin": 0, "aria-valuemax": 100,
      "aria-valuenow": Math.round(100 * job.progress), "aria-valuetext": progressText(job), "aria-label": `Job ${job.id} progress` },
    h("span", { style: { width: `${(100 * job.progress).toFixed(1)}%` } }));
    const cells = [
      h("td", {}, job.kind),
      h("td", { title: job.error || "" }, subject(job), job.error ? h("div", { class: "small", style: { color: "var(--err)" } }, job.error.slice(0, 120)) : null),
      h("td", {}, statusPill(job.status)),
      h("td", {}, h("div", { class: "progress-cell" }, bar, h("span", { class: "small" }, progressText(job)))),
      h("td", { class: "num" }, duration(job.elapsed)),
      h("td", { class: "num" }, job.status === "running" ? duration(job.eta) : "—"),
      h("td", { class: "small muted nowrap", title: stamp(job.created_at) }, ago(job.created_at)),
    ];
    if (!tr.cells.length) {
      // the job's select button: the keyboard's way to what a click on the row does
      tr.append(h("td", { class: "nowrap" }, h("button", { type: "button", class: "linkish", "aria-pressed": "false",
        title: `Show job ${job.id} below`, onclick: (ev) => {
          ev.stopPropagation();
          select(job.id);
        } }, `#${job.id}`)));
    }
    // keep the select and action buttons (and keyboard focus on them) while the job's state is unchanged
    while (tr.cells.length > 1 && !(tr.cells.length === 2 && tr.dataset.key === key)) tr.deleteCell(1);
    if (tr.cells.length === 2) tr.cells[0].after(...cells);
    else tr.append(...cells, h("td", {}, h("div", { class: "row-actions" }, ...actionsFor(job))));
    tr.dataset.key = key;
    tr.dataset.status = job.status;
  }

  function render() {
    const shown = jobs.filter(FILTERS[filter]);
    empty.hidden = shown.length > 0;
    table.hidden = shown.length === 0;
    const keep = new Set();
    let prev = null;
    for (const job of shown) {
      keep.add(job.id);
      let tr = rows.get(job.id);
      if (!tr) {
        tr = h("tr", { class: "clickable", dataset: { job: String(job.id) } });
        tr.addEventListener("click", () => select(job.id));
        rows.set(job.id, tr);
      }
      fillRow(tr, job);
      markSelected(tr, job.id === selected);
      if (prev ? prev.nextSibling !== tr : tbody.firstChild !== tr) {
        if (prev) prev.after(tr);
        else tbody.prepend(tr);
      }
      prev = tr;
    }
    for (const [id, tr] of rows) {
      if (!keep.has(id)) {
        tr.remove();
        rows.delete(id);
      }
    }
    renderDetail(false);
  }

  let detailParts = null;
  function renderDetail(force) {
    let job = jobs.find((j) => j.id === selected);
    if (!job && selected === null) job = jobs.find((j) => j.status === "running") || jobs[0];
    if (!job) {
      fill(detail);
      detailFor = null;
      return;
    }
    if (force || detailFor !== job.id) {
      if (stopCurve) stopCurve();
      stopCurve = null;
      detailFor = job.id;
      const stats = h("dl", { class: "kv" });
      const chart = chartBox(`Learning curve of job ${job.id}`, { id: "job-curve" });
      const extra = h("div", {});
      const actions = h("div", { class: "row" });
      const body = [h("div", { class: "card-b" }, stats), extra];
      if (job.kind === "train" && job.run_id) {
        body.splice(0, 1, h("div", { class: "card-b job-detail-grid" }, stats, chart));
        const csv = csvLink(csvUrl.curve(job.run_id), "Curve CSV", `Download the learning curve of run ${job.run_id} as CSV`);
        actions.append(csv);
        dataOf(chart, csv);
        stopCurve = liveCurve(chart, job.run_id);
      }
      fill(detail, card(`Job #${job.id}`, { id: "job-detail-card", sub: `${job.kind} · ${subject(job)}`, actions, body }));
      detailParts = { stats, extra, id: job.id };
    }
    fillDetail(job);
  }

  function fillDetail(job) {
    if (!detailParts || detailParts.id !== job.id) return;
    const { stats, extra } = detailParts;
    const runs = job.run_ids.length
      ? job.run_ids.slice(0, 12).map((r, i) => [i ? ", " : "", h("a", { href: `#/run/${r}` }, `#${r}`)])
      : "—";
    fill(stats, 
      h("dt", {}, "Status"), h("dd", {}, statusPill(job.status), job.note ? h("span", { class: "small muted" }, `  ${job.note}`) : null),
      h("dt", {}, "Progress"), h("dd", {}, progressText(job)),
      h("dt", {}, "Elapsed"), h("dd", {}, `${duration(job.elapsed)}${job.status === "running" ? ` · about ${duration(job.eta)} left` : ""}`),
      h("dt", {}, job.run_ids.length > 1 ? "Runs" : "Run"),
      h("dd", {}, runs, job.run_ids.length > 12 ? ` … (${job.run_ids.length})` : "",
        job.run_ids.length > 1 ? h("a", { class: "small", style: { marginLeft: "10px" }, href: `#/compare?runs=${job.run_ids.slice(0, 20).join(",")}` }, "compare them") : null),
      h("dt", {}, "Created"), h("dd", {}, stamp(job.created_at)),
      job.pid ? [h("dt", {}, "Worker pid"), h("dd", {}, String(job.pid))] : null,
      job.error ? [h("dt", {}, "Error"), h("dd", { style: { color: "var(--err)" } }, job.error)] : null,
    );
    if (job.kind === "sweep") {
      fill(extra, h("div", { class: "card-f" }, h("a", { href: `#/sweep/${job.id}` },
        job.status === "succeeded" ? "Open the sweep's charts →" : "The sweep's charts appear in its Sweep view when it finishes →")));
    } else if (job.kind === "search") {
      fill(extra, h("div", { class: "card-f" }, h("a", { href: `#/search/${job.id}` },
        job.status === "succeeded" ? "Open the search's ranked table and charts →" : "The ranking and charts appear in its Search view when it finishes →")));
    } else if (job.kind === "study") {
      fill(extra, h("div", { class: "card-f" }, h("a", { href: `#/studies?job=${job.id}` },
        job.status === "succeeded" ? "Open the study's figures and claims →" : "The figures appear on the Studies page when the study finishes →")));
    } else if (job.kind === "evaluate" && job.run_id) {
      fill(extra, h("div", { class: "card-f" }, h("a", { href: `#/run/${job.run_id}` }, `Open run #${job.run_id} for its evaluation →`)));
    }
  }

  const seen = new Map();
  async function refresh() {
    const res = await api.jobs({ limit: 200 });
    jobs = res.items;
    render();
    const news = progressNews(jobs, seen, detailFor);
    if (news.length) announce(news.slice(0, 3).join(". "));
    const count = (st) => jobs.filter((j) => j.status === st).length;
    if (res.count <= jobs.length) {
      document.dispatchEvent(new CustomEvent("jobcounts", { detail: { running: count("running"), queued: count("queued") } }));
    }
  }

  const stop = poll(async () => {
    await refresh();
  }, () => (jobs.some((j) => ACTIVE.has(j.status)) ? 1000 : 4000));

  return () => {
    stop();
    if (stopCurve) stopCurve();
  };
}
