// Entry point: the hash router, the header (server health, running jobs) and the theme.
import { api, poll } from "./api.js";
import * as compare from "./compare.js";
import * as composer from "./composer.js";
import * as jobs from "./jobs.js";
import * as model from "./model.js";
import * as replay from "./replay.js";
import * as run from "./run.js";
import * as runs from "./runs.js";
import { parseHash } from "./state/url.js";
import * as search from "./search.js";
import * as studies from "./studies.js";
import * as sweep from "./sweep.js";
import * as theme from "./theme.js";
import { purgeWithin } from "./charts.js";
import { fill, h } from "./dom.js";

const VIEWS = {
  compose: { mod: composer, title: "Compose a team", nav: "compose" },
  jobs: { mod: jobs, title: "Jobs", nav: "jobs" },
  runs: { mod: runs, title: "Runs", nav: "runs" },
  run: { mod: run, title: "Run", nav: "runs" },
  replay: { mod: replay, title: "Replay", nav: "runs" },
  compare: { mod: compare, title: "Compare", nav: "compare" },
  studies: { mod: studies, title: "Studies", nav: "studies" },
  sweep: { mod: sweep, title: "Sweep", nav: "sweep" },
  search: { mod: search, title: "Design search", nav: "search" },
  model: { mod: model, title: "Model", nav: "model" },
};

const main = document.getElementById("main");
let current = null;

function route() {
  const { view, arg, params } = parseHash();
  const spec = VIEWS[view] || VIEWS.compose;
  if (current && current.cleanup) current.cleanup();
  purgeWithin(main);
  fill(main);
  const root = h("div", { class: "view", "data-view": view });
  main.append(root);
  document.title = `${spec.title} · htlab`;
  for (const a of document.querySelectorAll(".tabs a")) {
    if (a.dataset.view === spec.nav) a.setAttribute("aria-current", "page");
    else a.removeAttribute("aria-current");
  }
  let cleanup = null;
  try {
    cleanup = spec.mod.mount(root, { arg, params });
  } catch (e) {
    console.error(e);
    root.append(h("p", { class: "notice err" }, `This view failed to open: ${e.message}`));
  }
  current = { view, cleanup: typeof cleanup === "function" ? cleanup : null };
}

function paintBadge(running, queued) {
  const badge = document.getElementById("jobs-badge");
  const active = running + queued;
  badge.hidden = active === 0;
  badge.textContent = String(active);
  badge.setAttribute("aria-label", `${running} running, ${queued} queued`);
}

function header() {
  const box = document.getElementById("health");
  const text = box.querySelector(".health-text");
  document.addEventListener("jobcounts", (e) => paintBadge(e.detail.running, e.detail.queued));
  poll(async () => {
    try {
      const hl = await api.health();
      box.className = "health ok";
      paintBadge(hl.jobs.running || 0, hl.jobs.queued || 0);
      text.textContent = `v${hl.version.split("+")[0]}`;
      box.title = `Server ${hl.version}, schema ${hl.schema_version}; jobs: ${Object.entries(hl.jobs)
        .map(([k, v]) => `${v} ${k}`).join(", ")}`;
    } catch {
      box.className = "health down";
      text.textContent = "server unreachable";
    }
  }, 3000);
}

theme.init();
header();
window.addEventListener("hashchange", route);
route();
