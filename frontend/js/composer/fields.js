// A labelled settings field, registered under its dotted request name so a 422 naming it is shown there.
import { h, nextId } from "../dom.js";

// Settings a sweep can vary: each gets a "vary" switch beside its label (the Sweep card, composer/vary.js).
const VARIABLE = new Set(["scenario.houses", "scenario.auxiliary", "scenario.horizon", "scenario.discount",
  "scenario.comm.channel", "episodes"]);

export function field(ctx, label, input, { hint, cls, fieldName } = {}) {
  const id = input.id || nextId("in");
  input.id = id;
  if (fieldName) {
    input.dataset.field = fieldName;
    ctx.fields[fieldName] = input;
  }
  const vary = fieldName && VARIABLE.has(fieldName) ? h("button", { type: "button", class: "btn sm ghost vary-switch",
    "aria-label": `Vary ${label} in a sweep`, title: "Vary this field over a list or a range of values (Sweep card)",
    dataset: { vary: fieldName }, onclick: () => ctx.varyField && ctx.varyField(fieldName.replace(/^scenario\./, "")) }, "vary") : null;
  return h("div", { class: `field ${cls || ""}` }, vary ? h("div", { class: "row between field-head" },
    h("label", { for: id }, label), vary) : h("label", { for: id }, label), input,
  hint ? h("span", { class: "hint" }, hint) : null);
}

export const numIn = (attrs) => h("input", { type: "number", inputmode: "numeric", ...attrs });

/** min / max of a number input from a served [lo, hi] bound. */
export function setRange(input, [lo, hi]) {
  input.min = String(lo);
  input.max = String(hi);
}
