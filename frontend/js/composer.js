// Team composer: agents as rows (capabilities, decision model, b_th, u, w), the paper's teams as starting
// points, scenario and training settings, and the launch of train jobs. The server validates; its 422
// names the field, and the message is shown at that input. The parts live in composer/: state (storage,
// bounds from /api/presets), team, scenario, training, launch and errors; this module wires them.
import { api } from "./api.js";
import { fieldErrors } from "./composer/errors.js";
import { launchCard } from "./composer/launch.js";
import { scenarioCard } from "./composer/scenario.js";
import { boundsFrom, fromPreset, loadSaved, store } from "./composer/state.js";
import { teamCard } from "./composer/team.js";
import { trainingCard } from "./composer/training.js";
import { varyCard } from "./composer/vary.js";
import { h, toast } from "./dom.js";

export { loadConfig } from "./composer/state.js";

export function mount(root) {
  const ctx = {
    root, state: loadSaved(), presets: null, bounds: boundsFrom(null),
    fields: {}, // dotted request field -> the input (or container) that shows its error
    save() {
      launch.paintPlan();
      store(ctx.state);
    },
    markModified() {
      if (ctx.state.preset && !ctx.state.modified) {
        ctx.state.modified = true;
        team.paintPresetNote();
      }
    },
    /** An input of the team table changed: the summary, chart and plan follow. */
    changed(inp) {
      ctx.markModified();
      ctx.errors.clear(inp);
      team.renderSummary();
      ctx.save();
    },
    /** Agents were added or removed: the table is drawn again, and focus goes where focusTarget() says. */
    structural(focusTarget) {
      ctx.markModified();
      ctx.errors.clearAll();
      team.render();
      vary.render();
      ctx.save();
      const el = typeof focusTarget === "function" ? focusTarget() : null;
      if (el) el.focus();
    },
    paintPlan: () => launch.paintPlan(),
    paintButtons: () => launch.paintButtons(),
    paintSettings() {
      scenario.paint();
      training.paint();
      team.paint();
      launch.paintModelLink();
      launch.paintButtons();
    },
    loadPreset(name) {
      const p = ctx.presets && ctx.presets.teams.find((t) => t.name === name);
      if (!p) return;
      const tr = ctx.state.training;
      const sweep = ctx.state.sweep; // the varied fields stay across a preset load
      ctx.state = fromPreset(p, ctx.presets.scenarios, { episodes: tr.episodes, seeds: tr.seeds, seed: tr.seed,
        learner: tr.learner || "", evaluate: tr.evaluate, trials: tr.trials });
      if (sweep) ctx.state.sweep = sweep;
      ctx.errors.clearAll();
      renderAll();
      ctx.save();
      toast(`Loaded ${p.name}: ${p.description}`);
    },
  };
  const launch = launchCard(ctx);
  const team = teamCard(ctx);
  const scenario = scenarioCard(ctx);
  const training = trainingCard(ctx);
  const vary = varyCard(ctx);
  ctx.errors = fieldErrors(ctx);

  const capRange = h("span", {});
  const head = h("div", { class: "page-head" },
    h("div", {}, h("h1", {}, "Compose a team"),
      h("p", {}, "Each agent: fire, rescue, sensing and comm capability (", capRange, "), a decision model (rational, or "
        + "noisy-rational with inverse temperature θ, Eq. 7), belief reward threshold b_th, uniform prior u, partial-credit weight w.")),
    h("div", { class: "actions" }, launch.topTrain));
  root.append(head, h("div", { class: "stack" }, team.el,
    h("div", { class: "grid three settings" }, scenario.el, training.el, launch.el), vary.el));

  function renderAll() {
    capRange.textContent = ctx.bounds.capability.join("–");
    team.render();
    vary.render();
    ctx.paintSettings();
  }

  api.presets().then((p) => {
    ctx.presets = p;
    ctx.bounds = boundsFrom(p.limits);
    team.setPresets(p);
    scenario.setPresets(p);
    if (!ctx.state) {
      const def = p.teams.find((t) => t.name === "fig4-nh1") || p.teams[0];
      ctx.state = fromPreset(def, p.scenarios);
      store(ctx.state);
    }
    renderAll();
  }).catch((e) => {
    root.append(h("p", { class: "notice err" }, `Could not load presets: ${e.message}`));
  });

  return () => {
    launch.stop();
    if (ctx.state) store(ctx.state);
  };
}
