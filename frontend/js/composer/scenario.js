// The scenario card: a base scenario from the presets, and its houses, horizon, discount, start, optional
// sudden event and deadline steps, and comm channel.
import { card, h } from "../dom.js";
import { field, numIn, setRange } from "./fields.js";
import { parse } from "./state.js";

export function scenarioCard(ctx) {
  const F = ctx.fields;
  const scenarioSelect = h("select", { id: "scenario-base" });
  const houses = numIn({ step: 1 });
  const aux = numIn({ step: 1 });
  const horizon = numIn({ step: 1 });
  const heavy = h("input", { type: "checkbox", id: "heavy-start" });
  const suddenOn = h("input", { type: "checkbox", id: "sudden-on" });
  const sudden = numIn({ step: 1, "aria-label": "Sudden event step" });
  const deadlineOn = h("input", { type: "checkbox", id: "deadline-on" });
  const deadline = numIn({ step: 1, "aria-label": "Deadline step" });
  const discount = numIn({ step: 0.01 });
  const channel = h("select", {}, ...["all", "ring", "none"].map((c) => h("option", { value: c }, c)));
  sudden.dataset.field = "scenario.sudden_event";
  F["scenario.sudden_event"] = sudden;
  deadline.dataset.field = "scenario.deadline";
  F["scenario.deadline"] = deadline;
  F["scenario.initial"] = heavy;

  const el = card("Scenario", {
    id: "scenario-card",
    body: h("div", { class: "card-b fields" },
      field(ctx, "Base scenario", scenarioSelect, { cls: "full", fieldName: "scenario.name" }),
      field(ctx, "Houses", houses, { fieldName: "scenario.houses", hint: "tasks on a line" }),
      field(ctx, "Auxiliary houses", aux, { fieldName: "scenario.auxiliary", hint: "0 in training, 4 in evaluation" }),
      field(ctx, "Horizon", horizon, { fieldName: "scenario.horizon", hint: "steps per episode" }),
      field(ctx, "Discount", discount, { fieldName: "scenario.discount" }),
      h("div", { class: "field full" },
        h("label", { class: "check" }, heavy, "Heavy start (all demands ≥ 3)")),
      h("div", { class: "field" }, h("label", { class: "check", for: "sudden-on" }, suddenOn, "Sudden event at step"), sudden,
        h("span", { class: "hint" }, "evaluation only: fires jump to 4")),
      h("div", { class: "field" }, h("label", { class: "check", for: "deadline-on" }, deadlineOn, "Deadline at step"), deadline,
        h("span", { class: "hint" }, "failure if demands remain")),
      field(ctx, "Comm channel", channel, { fieldName: "scenario.comm.channel", cls: "full" })),
  });

  function applyBounds() {
    const b = ctx.bounds;
    setRange(houses, b.houses);
    setRange(aux, b.auxiliary);
    setRange(horizon, b.horizon);
    setRange(sudden, b.step);
    setRange(deadline, b.step);
    setRange(discount, b.discount);
  }

  function paint() {
    const sc = ctx.state.scenario;
    applyBounds();
    scenarioSelect.value = ctx.state.scenarioBase;
    if (scenarioSelect.value !== ctx.state.scenarioBase) {
      scenarioSelect.append(h("option", { value: ctx.state.scenarioBase }, `${ctx.state.scenarioBase} (from a run)`));
      scenarioSelect.value = ctx.state.scenarioBase;
    }
    houses.value = String(sc.houses ?? "");
    aux.value = String(sc.auxiliary ?? 0);
    horizon.value = String(sc.horizon ?? "");
    discount.value = String(sc.discount ?? "");
    heavy.checked = sc.initial === "heavy";
    suddenOn.checked = sc.sudden_event !== null && sc.sudden_event !== undefined;
    sudden.value = suddenOn.checked ? String(sc.sudden_event) : "10";
    sudden.disabled = !suddenOn.checked;
    deadlineOn.checked = sc.deadline !== null && sc.deadline !== undefined;
    deadline.value = deadlineOn.checked ? String(sc.deadline) : "30";
    deadline.disabled = !deadlineOn.checked;
    channel.value = (sc.comm && sc.comm.channel) || "all";
  }

  function setPresets(p) {
    scenarioSelect.replaceChildren(...p.scenarios.map((s) => h("option", { value: s.name },
      `${s.name} — ${s.houses} houses${s.auxiliary ? ` (+${s.auxiliary} aux)` : ""}, horizon ${s.horizon}`)));
  }

  const bind = (inp, key) => {
    inp.addEventListener("input", () => {
      ctx.state.scenario[key] = parse(inp.value);
      ctx.markModified();
      ctx.errors.clear(inp);
      ctx.save();
    });
  };
  bind(houses, "houses");
  bind(aux, "auxiliary");
  bind(horizon, "horizon");
  bind(discount, "discount");
  heavy.addEventListener("change", () => {
    ctx.state.scenario.initial = heavy.checked ? "heavy" : "random";
    ctx.markModified();
    ctx.save();
  });
  // An optional step (sudden event, deadline): a checkbox switches its number input on and off.
  const bindOptionalStep = (toggle, input, key) => {
    toggle.addEventListener("change", () => {
      input.disabled = !toggle.checked;
      ctx.state.scenario[key] = toggle.checked ? parse(input.value) : null;
      ctx.errors.clear(input);
      ctx.markModified();
      ctx.save();
    });
    input.addEventListener("input", () => {
      ctx.state.scenario[key] = parse(input.value);
      ctx.errors.clear(input);
      ctx.save();
    });
  };
  bindOptionalStep(suddenOn, sudden, "sudden_event");
  bindOptionalStep(deadlineOn, deadline, "deadline");
  channel.addEventListener("change", () => {
    ctx.state.scenario.comm = { ...(ctx.state.scenario.comm || {}), channel: channel.value };
    ctx.markModified();
    ctx.save();
  });
  scenarioSelect.addEventListener("change", () => {
    const sc = ctx.presets.scenarios.find((s) => s.name === scenarioSelect.value);
    if (!sc) return;
    ctx.state.scenarioBase = sc.name;
    ctx.state.scenario = { ...sc };
    ctx.markModified();
    ctx.errors.clearAll();
    ctx.paintSettings();
    ctx.save();
  });

  return { el, paint, setPresets };
}
