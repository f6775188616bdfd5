// A 422 from the server names a dotted field ("config.team.agents[1].fire"); the message is shown at that
// input (in its table cell, or under its field), and cleared when the input changes.
import { fill, h, nextId } from "../dom.js";

export function fieldErrors(ctx) {
  const errors = new Map(); // field -> {el, msg}

  function fieldElement(field) {
    if (!field) return null;
    const f = field.replace(/^config\./, "");
    if (ctx.fields[f]) return ctx.fields[f];
    const direct = ctx.root.querySelector(`[data-field="${CSS.escape(f)}"]`);
    if (direct) return direct;
    // a team-level or scenario-level error that names no single input: the closest container
    if (f === "team.agents" || f === "team") return ctx.fields.team;
    if (f.startsWith("scenario.initial")) return ctx.fields["scenario.initial"];
    return null;
  }

  function show(field, message) {
    const el = fieldElement(field);
    const text = message.replace(/^[\w.[\]]+: /, "");
    if (!el) return false;
    el.classList.add("invalid");
    el.setAttribute("aria-invalid", "true");
    const id = nextId("err");
    const msg = h("div", { class: "field-error", id, role: "alert", dataset: { errorFor: field } }, text);
    el.setAttribute("aria-describedby", id);
    const td = el.closest("td");
    if (td && el !== ctx.fields.team) {
      td.classList.add("cell-error");
      td.append(msg);
    } else if (el === ctx.fields.team) {
      ctx.teamSummary.before(h("div", { class: "notice err", style: { margin: "10px 14px" }, dataset: { errorFor: field } }, message));
    } else {
      (el.closest(".field") || el.parentElement).append(msg);
    }
    errors.set(field, { el, msg });
    return true;
  }

  function unmark(el, msg) {
    el.classList.remove("invalid");
    el.removeAttribute("aria-invalid");
    el.removeAttribute("aria-describedby");
    msg.remove();
    const td = el.closest("td");
    if (td) td.classList.remove("cell-error");
  }

  function clear(inp) {
    for (const [f, { el, msg }] of errors) {
      if (el === inp || el.contains(inp)) {
        unmark(el, msg);
        errors.delete(f);
      }
    }
    fill(ctx.launchMsg);
  }

  function clearAll() {
    for (const { el, msg } of errors.values()) unmark(el, msg);
    errors.clear();
    for (const n of ctx.root.querySelectorAll(".notice.err[data-error-for]")) n.remove();
    fill(ctx.launchMsg);
  }

  return { fieldElement, show, clear, clearAll };
}
