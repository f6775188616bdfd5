// One job-results page, shared by the Studies, Sweep and Search views: a head (the title and a line about the
// job's request), the job card (status, share done, phase, time left, the job's note or error, Cancel and a link
// to the Jobs view), polling GET /api/jobs/{id} while the job is queued or running, and the results fetched once
// when it ends and drawn by the view's `render`. A request that fails shows an error notice in the job card (and
// the poll keeps trying, so a server that comes back is picked up), never only a console warning.
import { api, poll } from "./api.js";
import { announce, card, fill, h, icon, statusPill, toast } from "./dom.js";
import { duration, pct } from "./format.js";

export const ACTIVE = new Set(["queued", "running"]);

/** "waiting for a worker", "42% done · stage one: potentials · about 1m 05s left". */
export function progressLine(job, phaseText = (p) => p) {
  if (job.status === "queued") return "waiting for a worker";
  const bits = [`${pct(job.progress)} done`];
  if (job.status === "running" && job.phase) bits.push(phaseText(job.phase));
  if (job.status === "running" && Number.isFinite(job.eta)) bits.push(`about ${duration(job.eta)} left`);
  return bits.join(" · ");
}

/**
 * Mount the page into `root`; returns its cleanup (stop polling).
 *  prefix     ids of the parts: <prefix>-about, -jobcard (the job card), -status, -error, -content (the tests and the views' CSS use them)
 *  kind       the job kind the page shows; a job of another kind is an error notice with a link to the Jobs view
 *  title      (id) -> the heading; level: 1 (a page of its own) or 2 (inside a view with its own h1)
 *  about      (job) -> one line on what the job does, from its request
 *  load       (id) -> the results request (GET /api/{studies,sweeps,searches}/{id}); called when the job ends
 *  render     (content, response) -> draws the results once
 *  what       "sweep": in the notices ("This sweep has no results …")
 *  phaseText  (phase) -> how a running job's phase is said
 *  pendingText   what appears where the results will be while the job runs
 */
export function jobResults(root, { id, kind, prefix, title, about, load, render, what = kind, level = 1, phaseText,
  pendingText = "The results appear here when the job finishes; the Jobs view shows live curves." }) {
  const heading = h(level === 1 ? "h1" : "h2", { class: level === 1 ? null : "job-title" }, title(id));
  const aboutEl = h("p", { id: `${prefix}-about` }, "");
  const status = h("div", { class: "card-b stack", id: `${prefix}-status`, dataset: { job: String(id) }, hidden: true });
  const notice = h("div", { id: `${prefix}-error`, role: "alert" });
  const actions = h("div", { class: "row" }, h("a", { class: "btn sm ghost", href: `#/jobs?job=${id}` }, "Open the job"));
  const content = h("div", { class: "stack", id: `${prefix}-content` });
  root.append(h("div", { class: level === 1 ? "page-head" : "job-head" }, h("div", {}, heading, aboutEl)),
    h("div", { class: "stack" }, card("Job", { id: `${prefix}-jobcard`, actions, body: [status, notice] }), content));

  let job = null;
  let drawn = false;
  let seen = null; // the status last shown, to announce a change once

  function paintCancel() {
    const cancel = actions.querySelector("[data-action=cancel]");
    const want = job && ACTIVE.has(job.status) && !job.cancel_requested;
    if (want && !cancel) {
      actions.prepend(h("button", { type: "button", class: "btn sm danger", dataset: { action: "cancel" },
        "aria-label": `Cancel job ${id}`, onclick: async () => {
          try {
            job = await api.cancel(id);
            toast(`Cancel requested for job #${id}`);
            paintJob();
          } catch (e) {
            showError(`Could not cancel job #${id}: ${e.detail || e.message}`);
          }
        } }, icon("stop"), "Cancel"));
    } else if (!want && cancel) {
      cancel.remove();
    }
  }

  function paintJob() {
    const active = ACTIVE.has(job.status);
    status.hidden = false;
    fill(status,
      h("div", { class: "row" }, statusPill(job.status), h("span", { class: "muted", dataset: { part: "progress" } }, progressLine(job, phaseText)),
        job.cancel_requested && active ? h("span", { class: "small muted" }, "cancelling…") : null),
      active ? h("div", { class: "progress", role: "progressbar", "aria-label": `${what[0].toUpperCase()}${what.slice(1)} progress`,
        "aria-valuenow": String(Math.round(100 * job.progress)), "aria-valuemin": "0", "aria-valuemax": "100",
        "aria-valuetext": progressLine(job, phaseText) },
      h("span", { style: { width: `${(100 * job.progress).toFixed(1)}%` } })) : null,
      job.note ? h("p", { class: "small muted", style: { margin: 0 }, dataset: { part: "note" } }, job.note) : null,
      job.error ? h("p", { class: "notice err", style: { margin: 0 }, dataset: { part: "job-error" } }, `The job failed: ${job.error}`) : null,
      active ? h("p", { class: "muted small", style: { margin: 0 } }, pendingText) : null,
      !active && job.status !== "succeeded" ? h("p", { class: "muted small", style: { margin: 0 } },
        `This ${what} has no results (its job ${job.status}).`) : null);
    aboutEl.textContent = about(job);
    paintCancel();
    if (seen !== null && seen !== job.status) announce(`${what[0].toUpperCase()}${what.slice(1)} #${id} ${job.status}`);
    seen = job.status;
  }

  function showError(text) {
    fill(notice, h("p", { class: "notice err", style: { margin: "0 16px 14px" } }, text));
  }

  return poll(async () => {
    try {
      job = await api.job(id);
    } catch (e) {
      if (e.name === "AbortError") throw e;
      if (e.status === 404) {
        status.hidden = true;
        showError(`Job #${id} not found: it may have been deleted.`);
        return false;
      }
      showError(`Could not load job #${id}: ${e.detail || e.message}. Trying again…`);
      return true;
    }
    if (job.kind !== kind) {
      status.hidden = true;
      showError(`Job #${id} is a ${job.kind} job, not a ${kind}.`);
      return false;
    }
    fill(notice);
    paintJob();
    if (ACTIVE.has(job.status)) return true;
    if (job.status !== "succeeded" || drawn) return false;
    let res;
    try {
      res = await load(id);
    } catch (e) {
      if (e.name === "AbortError") throw e;
      showError(`Could not load the ${what}'s results: ${e.detail || e.message}. Trying again…`);
      return true;
    }
    if (!res.results) {
      fill(content, h("p", { class: "muted small" }, `This ${what} stored no results.`));
      return false;
    }
    drawn = true;
    render(content, res);
    return false;
  }, () => (job && ACTIVE.has(job.status) ? 2000 : 4000));
}
