"""Units of work: train one stacked group of runs (resuming from checkpoints), evaluate runs.

A train or study job is a list of units (`plan["units"]`); each unit is runs
that share a `Trainer` (stacked: same scenario, team size, learner params and
episode count) and, optionally, an evaluation protocol run on all of them once
trained. The training and the evaluation are core.experiments.pipeline's; this module
says where they report: progress, curve points, checkpoints and evaluations go
to the job's context. A unit resumes from its runs' checkpoints; a run an
earlier attempt already evaluated is not evaluated again.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from core.evaluation.evaluate import EvalConfig, TrialResults
from core.experiments import pipeline
from core.learning import checkpoint
from core.learning.config import TrainConfig, config_from_dict
from core.learning.trainer import Trainer

from ..versioning import code_version
from .context import JobContext
from .resume import resume

log = logging.getLogger("htlab.jobs")
EVAL_SHARE = 0.1  # share of a job's progress bar given to its evaluations when it has both


def eval_to_dict(ec: EvalConfig) -> dict:
    d = dataclasses.asdict(ec)
    d["baselines"] = list(ec.baselines)
    return d


def eval_from_dict(d: dict) -> EvalConfig:
    d = dict(d)
    if "baselines" in d:
        d["baselines"] = tuple(d["baselines"])
    return EvalConfig(**d)


class Progress:
    """Job-level progress: training episodes over all units, then evaluations."""

    def __init__(self, ctx: JobContext, episodes_total: int, evals_total: int):
        self.ctx, self.total, self.evals_total = ctx, episodes_total, evals_total
        self.done = 0
        self.evals = 0

    @property
    def fraction(self) -> float:
        t = self.done / self.total if self.total else 1.0
        if not self.evals_total:
            return t
        e = self.evals / self.evals_total
        return e if not self.total else (1 - EVAL_SHARE) * t + EVAL_SHARE * e

    def report(self, phase: str, **kw) -> None:
        self.ctx.progress(min(self.fraction, 0.999), episodes_done=self.done, phase=phase, **kw)


def _save_all(ctx: JobContext, trainer: Trainer, run_ids: list[int], dirs) -> int:
    for k, (rid, d) in enumerate(zip(run_ids, dirs, strict=True)):
        checkpoint.save(trainer, k, d, {"code_version": code_version(), "run_id": rid, "job_id": ctx.job["id"]})
    return trainer.episodes_done


def train_summary(curve: list[dict], window: int = 20) -> dict:
    last = curve[-window:]
    if not last:
        return {"episodes_done": 0}
    s = np.array([r["system_score"] for r in last])
    b = np.array([r["belief_reward"] for r in last])
    return {"episodes_done": len(curve), "score_last20": float(s.mean()), "score_last20_std": float(s.std()),
            "belief_last20": float(b.mean())}


def train_unit(ctx: JobContext, run_ids: list[int], progress: Progress) -> tuple[Trainer, list[TrainConfig]]:
    """Train the runs stacked, from their checkpoints if any; curve points after every round."""
    configs = [config_from_dict(ctx.run(rid)["config"]) for rid in run_ids]
    dirs = [ctx.run_dir(rid) for rid in run_ids]
    if (why := configs[0].untrained()) is not None:  # stacked runs share the budget and the learner
        prior = ctx.job.get("note") or ""  # a requeue's note (what happened to the last attempt) stays first
        if "never trained" not in prior:
            ctx.note(f"{prior}; never trained: {why}" if prior else f"never trained: {why}")

    def on_round(tr: Trainer, rows: list[list[dict]]) -> None:
        progress.done += sum(len(r) for r in rows)
        eps = {rid: min(tr.episodes_done, c.episodes) for rid, c in zip(run_ids, configs, strict=True)}
        progress.report("training", curves={rid: rows[k] for k, rid in enumerate(run_ids)}, run_episodes=eps)

    def save(tr: Trainer) -> None:
        ctx.checkpointed(run_ids, _save_all(ctx, tr, run_ids, dirs))

    def from_checkpoints(cs: list[TrainConfig]) -> Trainer | None:
        saved = [ctx.run(rid).get("checkpoint_episode") for rid in run_ids]
        trainer, why = resume(dirs, run_ids, cs, saved)
        if why:  # never a silent restart: the job says so where its status is shown
            log.warning("job %s: restarted from episode 0: %s", ctx.job["id"], why)
            ctx.note(f"restarted from episode 0: {why}")
        return trainer

    hooks = pipeline.Hooks(on_round=on_round, check_stop=ctx.check_stop, resume=from_checkpoints,
                           checkpoint=save, checkpoint_every=ctx.checkpoint_every)
    trainer, saved_at = pipeline.start(configs, hooks)
    if saved_at is None:
        ctx.files.delete_all(run_ids)  # a fresh start: no stale checkpoint stays beside the new curve
    start = trainer.episodes_done
    progress.done += sum(min(start, c.episodes) for c in configs)
    ctx.start_runs({rid: min(start, c.episodes) for rid, c in zip(run_ids, configs, strict=True)})
    progress.report("training")
    pipeline.train(trainer, hooks, saved_at)
    ctx.finish_runs({rid: train_summary(trainer.curves[k]) for k, rid in enumerate(run_ids)})
    return trainer, configs


def eval_run_summary(summary: dict) -> dict:
    t = summary["team"]
    return {"mean_score": t["mean"], "score_std": t["std"], "score_ci95": t["ci95"],
            "failure_rate": t["failure_rate"], "completion_step_mean": t["completion_step_mean"],
            "completion_score": t.get("completion_score"), "eval_trials": t["trials"],
            "potential_fraction": t.get("potential_fraction"), "planner_fraction": t.get("planner_fraction"),
            "baseline_mean_score": {k: v["mean"] for k, v in summary["baselines"].items()}}


def evaluate_group(ctx: JobContext, run_ids: list[int], configs: list[TrainConfig], net, ec: EvalConfig,
                   progress: Progress, skip: dict[int, int] | None = None) -> dict[int, int]:
    """Evaluate stacked teams (net holds len(run_ids) * n groups) on the same trials, each beside the
    baselines; store each run's result. Returns run_id -> eval_id."""
    skip = skip or {}
    out = {rid: skip[rid] for rid in run_ids if rid in skip}
    todo = [k for k, rid in enumerate(run_ids) if rid not in skip]
    progress.evals += len(out)
    if not todo:
        return out
    protocol = eval_to_dict(ec.validate(configs[0].scenario))

    def store(k: int, r: dict) -> None:
        summary = r["report"]
        trials = {"team": r["trials"].rows(), **{name: b.rows() for name, b in r["baselines"].items()}}
        out[run_ids[k]] = ctx.save_evaluation(run_ids[k], protocol=protocol, summary=summary, trials=trials,
                                              run_summary=eval_run_summary(summary))
        progress.evals += 1
        progress.report("evaluating")

    progress.report("evaluating")
    pipeline.evaluate(net, configs, ec, todo=todo,
                      hooks=pipeline.Hooks(guard=ctx.interruptible, on_evaluated=store))
    return out


def run_units(ctx: JobContext) -> dict[int, int]:
    """Train (and evaluate) every unit of the job's plan. Returns run_id -> eval_id of the evaluated runs."""
    units = ctx.job["plan"]["units"]
    total = sum(ctx.run(rid)["episodes_total"] for u in units for rid in u["runs"])
    progress = Progress(ctx, total, sum(len(u["runs"]) for u in units if u.get("eval")))
    done = ctx.evaluations_done()
    eval_ids: dict[int, int] = {}
    for u in units:
        trainer, configs = train_unit(ctx, u["runs"], progress)
        if u.get("eval"):
            eval_ids.update(evaluate_group(ctx, u["runs"], configs, trainer.online, eval_from_dict(u["eval"]),
                                           progress, skip=done))
        del trainer
    return eval_ids


def trial_results(rows: list[dict]) -> TrialResults:
    score = np.array([r["score"] for r in rows], dtype=float)
    comp = np.array([-1 if r["completion_step"] is None else r["completion_step"] for r in rows], dtype=int)
    failed = np.array([bool(r["failed"]) for r in rows])
    only = [r.get("completion_score") for r in rows]  # None: stored before the completion-only score was kept
    return TrialResults(score, comp, failed, None if any(x is None for x in only) else np.array(only, dtype=float))
