"""One experiment pipeline: a plan of configs -> trained stacked -> evaluated beside the baselines -> summarised.

Every way htlab runs experiments goes through it: `htlab reproduce` (core.studies.catalog.run), the local
workers' jobs (server/jobs/units.py) and the Ray tasks (server/executors/ray/, ray_study.py). They differ
only in where the pieces run and where progress and checkpoints go, which they say through `Hooks`;
none of that is known here.

* A `Plan` is runs (`Item`: a label, the variant it is a seed of, a TrainConfig) in `Group`s that share
  one `Trainer` (core.learning.learner.stack_key) and one evaluation protocol. `make_plan` takes any list of
  configs; `grid` lays out teams x scenarios x seeds; core.studies.catalog builds the paper's studies with it.
* `start` resumes a group's Trainer from its checkpoints (the `resume` hook) or starts it fresh; `train`
  runs it to the end with the hooks: progress after every round, a stop check before each, checkpoints
  every `checkpoint_every` episodes, on a stop that keeps its progress, and at the end.
* `evaluate` runs the trained teams on the protocol's trials (one batched call) and, where asked, the
  baselines on the same trials; `core.evaluation.evaluate.report` makes the summary (whatever it includes,
  e.g. the team's potential, is passed on as is).
* `run_group` is train then evaluate: the piece an executor may place anywhere; `stacks` is the one cut of
  a group into near-equal stacks of at most n runs, `split` cuts a plan's groups so (runs are
  stacking-invariant, so any cut gives the same numbers).
* `summarize(plan, results)`: per-variant statistics with the baselines (and potential) beside each;
  a study's plan (core.studies.catalog.StudyPlan) brings its own summary and claims.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace

import numpy as np

from core.evaluation.evaluate import (
    EvalConfig,
    TrialResults,
    evaluate_baselines,
    evaluate_nets,
    fractions,
    report,
)
from core.evaluation.evaluate import summarize as trial_summary
from core.learning.config import LearnerParams, TrainConfig, default_learner, stack_key
from core.learning.learner import make_trainer
from core.learning.trainer import Trainer
from core.spec.specs import ScenarioSpec, TeamSpec

# a baseline's fields in a summary; completion_score: the same score with system_w = 0 (completion only)
BRIEF = ("mean", "ci95", "std", "failure_rate", "completion_step_mean", "completion_score", "completion_score_ci95")
FRACTIONS = ("potential_fraction", "planner_fraction")  # a baseline's shares of the way, from its report


class Stopped(Exception):  # noqa: N818 - control flow, not an error
    """Raised by a hook to stop the pipeline between two steps. With `keep`, what was trained since the
    last checkpoint is checkpointed first (a shutdown resumes from it; a cancel does not)."""

    keep = False


@dataclass
class Hooks:
    """What the caller wants to hear and do; every field is optional."""

    on_round: Callable[[Trainer, list[list[dict]]], None] | None = None  # after a round: new curve rows per run
    check_stop: Callable[[], None] | None = None  # before each round; raises (e.g. Stopped) to stop
    resume: Callable[[list[TrainConfig]], Trainer | None] | None = None  # a Trainer from checkpoints, or None
    checkpoint: Callable[[Trainer], None] | None = None  # save every run of the trainer
    checkpoint_every: int = 0  # episodes between checkpoints; 0: only at the end (and on a keeping stop)
    guard: Callable[[], contextlib.AbstractContextManager] = contextlib.nullcontext  # around long calls
    on_evaluated: Callable[[int, dict], None] | None = None  # run k of the group evaluated: its result


@dataclass(frozen=True)
class Item:
    label: str  # unique in its plan
    variant: str  # the runs of a variant are its seeds
    config: TrainConfig


@dataclass(frozen=True)
class Group:
    """Runs trained in one Trainer and evaluated on one protocol (None: not evaluated)."""

    labels: list[str]
    variants: list[str]
    seeds: list[int]
    configs: list[TrainConfig]
    eval: EvalConfig | None
    with_baselines: list[bool]  # which runs are evaluated beside the baselines

    def __len__(self) -> int:
        return len(self.configs)

    def part(self, sl: slice) -> Group:
        return Group(self.labels[sl], self.variants[sl], self.seeds[sl], self.configs[sl], self.eval,
                     self.with_baselines[sl])

    def stacks(self, n: int) -> list[Group]:
        """The group in `stacks(len, n)` pieces: near-equal, at most n runs each, in order."""
        return [self.part(sl) for sl in stacks(len(self), n)]


@dataclass(frozen=True)
class Plan:
    name: str
    groups: list[Group]
    baselines: tuple[str, ...] | None = None  # baseline policies run beside the teams; None: the protocol's
    order: tuple[str, ...] = ()  # the labels as the configs were given (groups may reorder them)

    @property
    def total_episodes(self) -> int:
        return sum(c.episodes for g in self.groups for c in g.configs)

    @property
    def items(self) -> list[Item]:
        """Every run, in the order the configs were given."""
        its = {lab: Item(lab, v, c) for g in self.groups
               for lab, v, c in zip(g.labels, g.variants, g.configs, strict=True)}
        return [its[lab] for lab in self.order] if self.order else list(its.values())

    def by_variant(self) -> dict[str, list[str]]:
        """Variant -> its run labels, in plan order."""
        out: dict[str, list[str]] = {}
        for it in self.items:
            out.setdefault(it.variant, []).append(it.label)
        return out

    def summary(self, results: dict[str, dict]) -> dict:
        return generic_summary(self, results)


# ---------------------------------------------------------------------------------------------- plans
def make_plan(name: str, configs: Iterable[TrainConfig], eval: EvalConfig | None, *,
              labels: list[str] | None = None, variants: list[str] | None = None,
              baselines: tuple[str, ...] | None = None, baselines_once: bool = False) -> Plan:
    """A plan of arbitrary configs, grouped by what can share a Trainer (in order of first appearance).

    `labels` default to c0, c1, ...; `variants` to the labels. The baselines are run beside every run, or
    with `baselines_once` beside the lowest seed of each variant only (they do not depend on the seed)."""
    configs = [c.validate() for c in configs]
    labels = labels or [f"c{i}" for i in range(len(configs))]
    variants = variants or list(labels)
    if not configs or len({len(configs), len(labels), len(variants)}) != 1:
        raise ValueError("plan: need as many labels and variants as configs, and at least one config")
    if len(set(labels)) != len(labels):
        raise ValueError("plan: labels must be unique")
    first = {}
    for v, c in zip(variants, configs, strict=True):
        first[v] = min(first.get(v, c.seed), c.seed)
    keyed: dict[tuple, list[int]] = {}
    for i, c in enumerate(configs):
        keyed.setdefault(stack_key(c), []).append(i)
    groups = [Group([labels[i] for i in idx], [variants[i] for i in idx], [configs[i].seed for i in idx],
                    [configs[i] for i in idx], eval,
                    [not baselines_once or configs[i].seed == first[variants[i]] for i in idx])
              for idx in keyed.values()]
    return Plan(name, groups, baselines, tuple(labels))


def grid(teams: Mapping[str, TeamSpec], scenarios: Mapping[str, ScenarioSpec], seeds: Iterable[int], *,
         episodes: int, eval: EvalConfig | None, reward: str = "belief", learner: LearnerParams | None = None,
         name: str = "grid", **kw) -> Plan:
    """Teams x scenarios x seeds. A variant is `team` (or `team@scenario` with several scenarios); a run
    `<variant>/s<seed>`."""
    lp = learner or default_learner()
    configs, labels, variants = [], [], []
    for sname, sc in scenarios.items():
        for tname, team in teams.items():
            v = tname if len(scenarios) == 1 else f"{tname}@{sname}"
            for s in seeds:
                configs.append(TrainConfig(sc, team, episodes=episodes, seed=int(s), reward=reward, learner=lp,
                                           preset=v))
                labels.append(f"{v}/s{s}")
                variants.append(v)
    return make_plan(name, configs, eval, labels=labels, variants=variants, **kw)


def stacks(size: int, n: int) -> list[slice]:
    """`size` runs cut into ceil(size / n) contiguous stacks of near-equal size (at most n each, sizes
    differing by at most one), in order. The one cut of a group into stacks for every executor: Ray tasks,
    the local worker processes of `htlab reproduce`, a server job's pieces. Runs are stacking-invariant, so
    the cut changes no number, only how long the stacks take side by side."""
    k = max(1, math.ceil(size / max(1, n)))
    bounds = [round(i * size / k) for i in range(k + 1)]
    return [slice(a, b) for a, b in zip(bounds, bounds[1:], strict=False) if b > a]


def split(plan: Plan, runs_per_piece: Callable[[Group], int] | int) -> list[Group]:
    """The plan's groups cut into stacks of at most n runs each (`stacks`), in plan order."""
    return [p for g in plan.groups
            for p in g.stacks(runs_per_piece if isinstance(runs_per_piece, int) else runs_per_piece(g))]


# ---------------------------------------------------------------------------------------------- pieces
def start(configs: list[TrainConfig], hooks: Hooks | None = None) -> tuple[Trainer, int | None]:
    """The group's Trainer, resumed by `hooks.resume` when it can (then with the episode its checkpoints
    were saved at), else fresh (None)."""
    trainer = hooks.resume(configs) if hooks and hooks.resume else None
    return (make_trainer(configs), None) if trainer is None else (trainer, trainer.episodes_done)


def train(trainer: Trainer, hooks: Hooks | None = None, saved_at: int | None = None) -> Trainer:
    """Run `trainer` (fresh, or resumed from a checkpoint saved at episode `saved_at`) to its end.
    Checkpoints go through `hooks.checkpoint`: every `checkpoint_every` episodes, on a stop that keeps
    its progress, and at the end unless the last one already holds everything."""
    h = hooks or Hooks()
    last = trainer.episodes_done if saved_at is None else saved_at
    try:
        while not trainer.finished:
            if h.check_stop:
                h.check_stop()
            rows = trainer.run_round()
            # Report first, then checkpoint: a checkpoint never gets ahead of the progress reported.
            if h.on_round:
                h.on_round(trainer, rows)
            due = h.checkpoint_every and trainer.episodes_done - last >= h.checkpoint_every
            if h.checkpoint and due and not trainer.finished:
                h.checkpoint(trainer)
                last = trainer.episodes_done
    except Stopped as e:
        # Stopped between rounds: the state is consistent, so keep every finished round.
        if e.keep and h.checkpoint and trainer.episodes_done > last:
            h.checkpoint(trainer)
        raise
    if h.checkpoint and (saved_at is None or trainer.episodes_done > last):
        h.checkpoint(trainer)
    return trainer


def evaluate(net, configs: list[TrainConfig], ec: EvalConfig, *, with_baselines: list[bool] | None = None,
             baselines: tuple[str, ...] | None = None, todo: Iterable[int] | None = None,
             hooks: Hooks | None = None) -> dict[int, dict]:
    """Run k of `net` (len(configs) stacked teams) -> {"trials"[, "baselines", "report"]}, for the runs in
    `todo` (default all). All teams play the same trials; the baselines too, where `with_baselines`."""
    h = hooks or Hooks()
    scenario = configs[0].scenario
    with h.guard():
        learned = evaluate_nets(net, [c.team for c in configs], scenario, ec)
    bcfg = ec if baselines is None else replace(ec, baselines=tuple(baselines))
    out = {}
    for k in range(len(configs)) if todo is None else todo:
        r: dict = {"trials": learned[k]}
        if with_baselines is None or with_baselines[k]:
            with h.guard():
                r["baselines"] = evaluate_baselines(scenario, configs[k].team, bcfg)
            r["report"] = report(learned[k], r["baselines"])
        out[k] = r
        if h.on_evaluated:
            h.on_evaluated(k, r)
    return out


def run_group(g: Group, hooks: Hooks | None = None, baselines: tuple[str, ...] | None = None) -> dict[str, dict]:
    """Train a group stacked (from its checkpoints, with a resume hook) and evaluate it:
    {label: {"curve", "trials", ["baselines", "report"]}}."""
    trainer, saved_at = start(g.configs, hooks)
    train(trainer, hooks, saved_at)
    out = {label: {"curve": trainer.curves[k]} for k, label in enumerate(g.labels)}
    if g.eval is not None:
        for k, r in evaluate(trainer.online, g.configs, g.eval, with_baselines=g.with_baselines,
                             baselines=baselines, hooks=hooks).items():
            out[g.labels[k]].update(r)
    return out


ProgressFn = Callable[[int, int], None]  # (episodes done, total)


def run(plan: Plan, on_progress: ProgressFn | None = None, hooks: Hooks | None = None) -> dict[str, dict]:
    """Every group of the plan in this process, one after the other."""
    done, total = [0], plan.total_episodes
    base = hooks or Hooks()

    def on_round(trainer, rows):
        done[0] += sum(len(r) for r in rows)
        if base.on_round:
            base.on_round(trainer, rows)
        if on_progress:
            on_progress(done[0], total)

    h = replace(base, on_round=on_round)
    results: dict[str, dict] = {}
    for g in plan.groups:
        results.update(run_group(g, h, plan.baselines))
    return results


# ---------------------------------------------------------------------------------------------- summary

def _volatile(key: str) -> bool:
    """Fields of a potential that describe the process that solved it (its timings, a cache), not the team."""
    return key == "cached" or "seconds" in key


def brief(r: TrialResults) -> dict:
    m = r.summary()
    return {k: m[k] for k in BRIEF}


def beside(results: dict[str, dict], labels: list[str], mean: float | None = None) -> dict:
    """What a variant is shown beside: the baselines of its first run that has them (they do not depend on
    the seed: every run plays the same trials), the team's potential (knows the state) and planner (knows the
    model, decides from its own belief) when core.evaluation.evaluate's report gives them, and the variant's
    `mean` as the shares of the way from random to each (core.evaluation.evaluate.fractions)."""
    r = next((results[lab] for lab in labels if "baselines" in results[lab]), {})
    rep = r.get("report") or {}
    base = {}
    for k, b in r.get("baselines", {}).items():
        base[k] = brief(b)
        for f in FRACTIONS:
            frac = rep.get("baselines", {}).get(k, {}).get(f)
            if frac is not None:
                base[k][f] = frac
    out: dict = {"baselines": base}
    for what in ("potential", "planner"):
        if rep.get(what) is not None:
            # how long the solve took, and whether a cache had it, say nothing about the team
            out[what] = {k: v for k, v in rep[what].items() if not _volatile(k)}
    if mean is not None:
        out.update({k: v for k, v in fractions(mean, {k: b["mean"] for k, b in base.items()}).items()
                    if v is not None})
    return out


def pooled(trials: list[TrialResults]) -> TrialResults:
    only = None if any(t.completion_score is None for t in trials) else np.concatenate([t.completion_score
                                                                                          for t in trials])
    return TrialResults(np.concatenate([t.score for t in trials]), np.concatenate([t.completion_step for t in trials]),
                        np.concatenate([t.failed for t in trials]), only)


def generic_summary(plan: Plan, results: dict[str, dict]) -> dict:
    """Per-variant statistics of a plan of configs (runs sharing a variant are its seeds), pooled over trials."""
    rows = []
    for v, labels in plan.by_variant().items():
        p = pooled([results[lab]["trials"] for lab in labels])
        s = trial_summary(p.score, p.completion_step, p.failed, p.completion_score)
        last = [float(np.mean([r["system_score"] for r in results[lab]["curve"][-20:]])) for lab in labels]
        rows.append({"label": v, "x": v, **s, "seeds": len(labels), "runs": labels,
                     "score_last20": float(np.mean(last)), **beside(results, labels, s["mean"])})
    study = {"name": plan.name, "title": f"custom study {plan.name}", "x_label": "variant", "variants": rows}
    return {"studies": {plan.name: study}, "claims": []}


def summarize(plan: Plan, results: dict[str, dict]) -> dict:
    """{"studies": {name: ...}, "claims": [...]}: the plan's own summary (a study's has its claims)."""
    return plan.summary(results)


__all__ = ["Group", "Hooks", "Item", "Plan", "Stopped", "beside", "brief", "evaluate", "grid", "make_plan", "run",
           "run_group", "split", "stacks", "summarize", "train"]
