"""Units of work: train one stacked group of runs (resuming from checkpoints), evaluate runs.

A train or study job is a list of units (`plan["units"]`); each unit is runs
that share a `Trainer` (stacked: same scenario, team size, learner params and
episode count) and, optionally, an evaluation protocol run on all of them once
trained. A unit resumes from its runs' checkpoints; a unit an earlier attempt
finished is skipped.
"""

from __future__ import annotations

import dataclasses
import logging
import shutil

import numpy as np

from core import checkpoint
from core.evaluation import EvalConfig, TrialResults, evaluate_baselines, evaluate_nets, report
from core.learner import TrainConfig, Trainer, config_from_dict

from ..versioning import code_version
from .context import Interrupted, JobContext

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


def _resume_or_start(dirs, configs: list[TrainConfig]) -> Trainer:
    if all(checkpoint.has_checkpoint(d) for d in dirs):
        try:
            eps = {checkpoint.read_config(d)[1].get("episodes_done") for d in dirs}
            if len(eps) == 1:
                return checkpoint.resume(dirs, configs)
            log.warning("checkpoints of a stacked group disagree (%s); restarting it", sorted(eps))
        except Exception as e:  # a corrupt or foreign checkpoint: train again from scratch
            log.warning("cannot resume from %s (%s: %s); restarting", dirs[0], type(e).__name__, e)
    for d in dirs:
        shutil.rmtree(d, ignore_errors=True)
    return Trainer(configs)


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
    trainer = _resume_or_start(dirs, configs)
    start = trainer.episodes_done
    progress.done += sum(min(start, c.episodes) for c in configs)
    ctx.start_runs({rid: min(start, c.episodes) for rid, c in zip(run_ids, configs, strict=True)})
    progress.report("training")
    last_ck = start
    try:
        while not trainer.finished:
            ctx.check_stop()
            rows = trainer.run_round()
            progress.done += sum(len(r) for r in rows)
            eps = {rid: min(trainer.episodes_done, c.episodes) for rid, c in zip(run_ids, configs, strict=True)}
            curves = {rid: rows[k] for k, rid in enumerate(run_ids)}
            # Points first, then the checkpoint: a checkpoint never gets ahead of the stored curve.
            progress.report("training", curves=curves, run_episodes=eps)
            if trainer.episodes_done - last_ck >= ctx.checkpoint_every and not trainer.finished:
                last_ck = _save_all(ctx, trainer, run_ids, dirs)
                ctx.checkpointed(run_ids, last_ck)
    except Interrupted:
        # Shutting down between rounds: the state is consistent, so keep every finished round.
        if trainer.episodes_done > last_ck:
            ctx.checkpointed(run_ids, _save_all(ctx, trainer, run_ids, dirs))
        raise
    if trainer.episodes_done > last_ck or not all(checkpoint.has_checkpoint(d) for d in dirs):
        ctx.checkpointed(run_ids, _save_all(ctx, trainer, run_ids, dirs))
    ctx.finish_runs({rid: train_summary(trainer.curves[k]) for k, rid in enumerate(run_ids)})
    return trainer, configs


def eval_run_summary(summary: dict) -> dict:
    t = summary["team"]
    return {"mean_score": t["mean"], "score_std": t["std"], "score_ci95": t["ci95"],
            "failure_rate": t["failure_rate"], "completion_step_mean": t["completion_step_mean"],
            "eval_trials": t["trials"],
            "baseline_mean_score": {k: v["mean"] for k, v in summary["baselines"].items()}}


def evaluate_group(ctx: JobContext, run_ids: list[int], configs: list[TrainConfig], net, ec: EvalConfig,
                   progress: Progress, skip: dict[int, int] | None = None) -> dict[int, int]:
    """Evaluate stacked teams (net holds len(run_ids) * n groups) on the same trials; store each run's result."""
    skip = skip or {}
    out = {rid: skip[rid] for rid in run_ids if rid in skip}
    todo = [k for k, rid in enumerate(run_ids) if rid not in skip]
    progress.evals += len(out)
    if not todo:
        return out
    scenario = configs[0].scenario
    progress.report("evaluating")
    with ctx.interruptible():
        learned = evaluate_nets(net, [c.team for c in configs], scenario, ec)
    for k in todo:
        with ctx.interruptible():
            base = evaluate_baselines(scenario, configs[k].team, ec)
        summary = report(learned[k], base)
        trials = {"team": learned[k].rows(), **{name: r.rows() for name, r in base.items()}}
        out[run_ids[k]] = ctx.save_evaluation(run_ids[k], protocol=eval_to_dict(ec.validate(scenario)),
                                              summary=summary, trials=trials, run_summary=eval_run_summary(summary))
        progress.evals += 1
        progress.report("evaluating")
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
    return TrialResults(score, comp, failed)
