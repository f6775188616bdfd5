// A labelled settings field, registered under its dotted request name so a 422 naming it is shown there.
import { h, nextId } from "../dom.js";

export function field(ctx, label, input, { hint, cls, fieldName } = {}) {
  const id = input.id || nextId("in");
  input.id = id;
  if (fieldName) {
    input.dataset.field = fieldName;
    ctx.fields[fieldName] = input;
  }
  return h("div", { class: `field ${cls || ""}` }, h("label", { for: id }, label), input,
    hint ? h("span", { class: "hint" }, hint) : null);
}

export const numIn = (attrs) => h("input", { type: "number", inputmode: "numeric", ...attrs });

/** min / max of a number input from a served [lo, hi] bound. */
export function setRange(input, [lo, hi]) {
  input.min = String(lo);
  input.max = String(hi);
}
