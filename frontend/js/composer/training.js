// The training card: episodes, how many seeds (one train job each) from which first seed, the training
// reward, the learner (GET /api/presets' named learners; none chosen: the server's default), the evaluation
// after training, and the runs' label.
import { card, fill, h, nextId } from "../dom.js";
import { field, numIn, setRange } from "./fields.js";
import { parse } from "./state.js";

export function trainingCard(ctx) {
  const F = ctx.fields;
  const episodes = numIn({ step: 1 });
  const seeds = numIn({ step: 1 });
  const seed = numIn({ min: 0, step: 1 });
  const learner = h("select", { id: "learner" });
  const learnerHint = h("span", { id: "learner-hint" });
  const rewardName = nextId("reward");
  const rewardBelief = h("input", { type: "radio", name: rewardName, value: "belief", id: "reward-belief" });
  const rewardSystem = h("input", { type: "radio", name: rewardName, value: "system", id: "reward-system" });
  const evaluate = h("input", { type: "checkbox", id: "evaluate-after" });
  const trials = numIn({ step: 1, "aria-label": "Evaluation trials" });
  trials.dataset.field = "evaluation.trials";
  F["evaluation.trials"] = trials;
  const label = h("input", { type: "text", placeholder: "defaults to the preset name", maxlength: 64 });
  const rewardSeg = h("div", { class: "seg", role: "radiogroup", "aria-label": "Training reward", "data-field": "reward" },
    h("label", {}, rewardBelief, "belief"), h("label", {}, rewardSystem, "system"));
  F.reward = rewardSeg;
  const seedsHint = h("span", {});

  const el = card("Training", {
    id: "training-card",
    body: h("div", { class: "card-b fields" },
      field(ctx, "Episodes", episodes, { fieldName: "episodes" }),
      field(ctx, "Seeds", seeds, { fieldName: "seeds", hint: seedsHint }),
      field(ctx, "First seed", seed, { fieldName: "seed" }),
      h("div", { class: "field" }, h("span", { class: "label", id: "reward-label" }, "Reward"), rewardSeg,
        h("span", { class: "hint" }, "agent belief or true state")),
      h("div", { class: "field full" }, h("label", { class: "check", for: "evaluate-after" }, evaluate, "Evaluate after training, trials:"),
        trials),
      field(ctx, "Learner", learner, { fieldName: "learner.algorithm", cls: "full", hint: learnerHint }),
      field(ctx, "Label", label, { fieldName: "label", cls: "full" })),
  });

  function paint() {
    const b = ctx.bounds;
    const s = ctx.state;
    const tr = s.training;
    setRange(episodes, b.episodes);
    setRange(seeds, b.seeds);
    setRange(trials, b.trials);
    seedsHint.textContent = `runs of the same team, ${b.seeds[0]}–${b.seeds[1]}`;
    episodes.value = String(tr.episodes);
    seeds.value = String(tr.seeds);
    seed.value = String(tr.seed);
    rewardBelief.checked = tr.reward !== "system";
    rewardSystem.checked = tr.reward === "system";
    evaluate.checked = !!tr.evaluate;
    trials.value = String(tr.trials);
    trials.disabled = !tr.evaluate;
    const known = (ctx.presets && ctx.presets.learners) || [];
    const def = known.find((l) => l.default);
    fill(learner, ...known.map((l) => h("option", { value: l.name }, l.default ? `${l.name} (default)` : l.name)));
    learner.value = known.some((l) => l.name === tr.learner) ? tr.learner : (def ? def.name : "");
    const chosen = known.find((l) => l.name === learner.value);
    learnerHint.textContent = chosen ? chosen.description : "";
    label.value = tr.label || "";
    label.placeholder = s.preset && !s.modified ? s.preset : "custom";
  }

  const bind = (inp, key, conv = parse) => inp.addEventListener("input", () => {
    ctx.state.training[key] = conv(inp.value);
    ctx.errors.clear(inp);
    if (key === "seeds") ctx.paintButtons();
    ctx.save();
  });
  bind(episodes, "episodes");
  bind(seeds, "seeds");
  bind(seed, "seed");
  bind(trials, "trials");
  bind(label, "label", (v) => v);
  for (const r of [rewardBelief, rewardSystem]) {
    r.addEventListener("change", () => {
      ctx.state.training.reward = r.value;
      ctx.save();
    });
  }
  learner.addEventListener("change", () => {
    const known = (ctx.presets && ctx.presets.learners) || [];
    const def = known.find((l) => l.default);
    ctx.state.training.learner = def && learner.value === def.name ? "" : learner.value; // "": the default
    const chosen = known.find((l) => l.name === learner.value);
    learnerHint.textContent = chosen ? chosen.description : "";
    ctx.errors.clear(learner);
    ctx.save();
  });
  evaluate.addEventListener("change", () => {
    ctx.state.training.evaluate = evaluate.checked;
    trials.disabled = !evaluate.checked;
    ctx.save();
  });

  return { el, paint };
}
