"""Turn a validated job request into a queued job and its runs (in the web process).

Everything that can be checked before training is checked here, so a bad
request is a 4xx at submit time, not a failed job later: configs are built and
validated by the core, evaluation protocols against their scenario, and the
work and memory bounds of server.api.limits applied.
"""

from __future__ import annotations

import threading

from core.evaluation.evaluate import EvalConfig
from core.experiments import pipeline
from core.experiments.configs import build_config
from core.learning import checkpoint
from core.learning.config import TrainConfig, config_from_dict
from core.spec.specs import SpecError
from storage import Storage

from ..jobs.units import eval_to_dict
from ..settings import Settings
from ..versioning import code_version
from . import limits
from .errors import ApiError
from .schemas.jobs import (
    ConfigRunIn,
    EvaluateJobCreate,
    PresetRunIn,
    StudyCustomJobCreate,
    StudyNamedJobCreate,
    TrainSpec,
)
from .schemas.specs import EvaluationIn

CUSTOM_STUDY_TRIALS = 500


def build_train_config(spec: PresetRunIn | ConfigRunIn | TrainSpec, prefix: str = "") -> TrainConfig:
    config = spec.config.model_dump(exclude_unset=True) if spec.config is not None else None
    preset = getattr(spec, "preset", None)  # a ConfigRunIn has none
    if preset is None:
        for key in ("scenario", "team"):
            if key not in (config or {}):
                f = f"{prefix}.config.{key}" if prefix else f"config.{key}"
                raise ApiError(422, f"{f}: required when no preset is given", f)
    try:
        cfg = build_config(preset, config, episodes=spec.episodes, seed=spec.seed, horizon=spec.horizon,
                           reward=spec.reward, num_envs=spec.num_envs)
        limits.check_config(cfg)
    except SpecError as e:
        # core names config fields "config.<path>"; the body's top-level fields map to themselves
        raise ApiError.from_spec(e, prefix=prefix) from None
    except (TypeError, ValueError) as e:
        f = f"{prefix}.config" if prefix else "config"
        raise ApiError(422, f"{f}: {e}", f) from None
    return cfg


def build_eval(ev: EvaluationIn | None, cfg: TrainConfig, *, prefix: str, strip: str = "evaluation",
               teams: int = 1, default_trials: int | None = None) -> EvalConfig | None:
    if ev is None and default_trials is None:
        return None
    d = ev.model_dump(exclude_none=True, exclude={"kind", "run_id"}) if ev is not None else {}
    if ev is None:
        d["trials"] = default_trials
    try:
        ec = EvalConfig(**d).validate(cfg.scenario, prefix="evaluation")
        limits.check_eval(ec, cfg.scenario, cfg.team.n, teams, field="evaluation.trials")
    except SpecError as e:
        raise ApiError.from_spec(e, prefix=prefix, strip=strip) from None
    return ec


def _run(cfg: TrainConfig, label: str, tags: list[str]) -> dict:
    return {"label": label, "preset": cfg.preset, "tags": list(tags), "config": cfg.to_dict(), "seed": cfg.seed,
            "code_version": code_version(), "episodes_total": cfg.episodes}


def plan_units(plan: pipeline.Plan, tags: list[str], *, field: str, max_episodes: int | None = None,
               eval_for=None) -> tuple[list[dict], list[dict], int]:
    """A plan's runs (new run rows) and units (each group's run indices and evaluation protocol), checked by
    the work limits; `field` is named when the total is too large. `eval_for(group)` gives a group's
    protocol where the plan has none (a custom study's default). A SpecError is the 422 naming its field."""
    runs_new, units = [], []
    try:
        for g in plan.groups:
            idx = []
            for label, cfg in zip(g.labels, g.configs, strict=True):
                if max_episodes is not None and cfg.episodes > max_episodes:
                    raise SpecError("episodes", f"must be at most {max_episodes} per run, got {cfg.episodes}")
                limits.check_config(cfg)
                idx.append(len(runs_new))
                runs_new.append(_run(cfg, label, tags))
            if g.eval is None:
                ec = eval_for(g)
            else:
                ec = g.eval.validate(g.configs[0].scenario)
                limits.check_eval(ec, g.configs[0].scenario, g.configs[0].team.n, len(g.configs))
            units.append({"runs": idx, "eval": eval_to_dict(ec)})
        total = sum(r["episodes_total"] for r in runs_new)
        limits.check_episodes(total, field)
    except SpecError as e:
        raise ApiError.from_spec(e) from None
    return runs_new, units, total


def submit_train(storage: Storage, settings: Settings, body) -> dict:
    """A TrainPresetJobCreate or TrainConfigJobCreate."""
    cfg = build_train_config(body)
    ec = build_eval(body.evaluation, cfg, prefix="evaluation")
    plan = {"units": [{"runs": [0], "eval": eval_to_dict(ec) if ec else None}],
            "checkpoint_every": body.checkpoint_every}
    run = _run(cfg, body.label or cfg.preset or "custom", body.tags)
    return storage.create_job("train", body.model_dump(exclude_none=True), plan=plan, runs_new=[run],
                              episodes_total=cfg.episodes, max_attempts=settings.max_attempts)


def submit_evaluate(storage: Storage, settings: Settings, body: EvaluateJobCreate) -> dict:
    run = storage.get_run(body.run_id)
    if run is None:
        raise ApiError(404, f"run_id: run {body.run_id} not found", "run_id")
    if run["status"] != "succeeded" or not checkpoint.has_checkpoint(settings.run_dir(run["id"])):
        raise ApiError(409, f"run_id: run {run['id']} is not trained (status {run['status']}); "
                       "evaluate a succeeded run", "run_id")
    cfg = config_from_dict(run["config"])
    ec = build_eval(body, cfg, prefix="")
    plan = {"run_id": run["id"], "eval": eval_to_dict(ec)}
    return storage.create_job("evaluate", body.model_dump(exclude_none=True), plan=plan, run_ids=[run["id"]],
                              max_attempts=settings.max_attempts)


def submit_study(storage: Storage, settings: Settings, body: StudyNamedJobCreate | StudyCustomJobCreate) -> dict:
    if isinstance(body, StudyNamedJobCreate):
        return _study_preset(storage, settings, body)
    return _study_configs(storage, settings, body)


def _study_preset(storage: Storage, settings: Settings, body: StudyNamedJobCreate) -> dict:
    from core.studies import robustness  # imported here: the web process needs it only for a study job

    plan_kw = {k: getattr(body, k) for k in ("episodes", "seeds", "trials", "variants") if getattr(body, k)}
    try:
        sp = robustness.plan(body.study, body.quick, **plan_kw)
    except SpecError as e:
        raise ApiError.from_spec(e) from None
    runs_new, units, total = plan_units(sp, body.tags, field="episodes")
    plan = {"study": body.study, "quick": body.quick, "plan_kw": plan_kw, "units": units,
            "checkpoint_every": body.checkpoint_every}
    return storage.create_job("study", body.model_dump(exclude_none=True), plan=plan, runs_new=runs_new,
                              episodes_total=total, max_attempts=settings.max_attempts)


def _study_configs(storage: Storage, settings: Settings, body: StudyCustomJobCreate) -> dict:
    cfgs = [build_train_config(item, prefix=f"configs[{i}]") for i, item in enumerate(body.configs)]
    variants = [item.label or f"c{i}" for i, item in enumerate(body.configs)]
    labels, seen = [], set()
    for i, (v, cfg) in enumerate(zip(variants, cfgs, strict=True)):
        label = v if variants.count(v) == 1 else f"{v}/s{cfg.seed}"
        if label in seen:
            label = f"{label}#{i}"
        seen.add(label)
        labels.append(label)
    # the same grouping (core.learning.learner.stack_key) every plan has; each group evaluated on the body's protocol
    plan = pipeline.make_plan(body.name or "custom", cfgs, None, labels=labels, variants=variants)
    runs_new, units, total = plan_units(
        plan, body.tags, field="configs",
        eval_for=lambda g: build_eval(body.evaluation, g.configs[0], prefix="evaluation", teams=len(g),
                                      default_trials=CUSTOM_STUDY_TRIALS))
    job_plan = {"name": body.name or "custom", "variants": dict(zip(labels, variants, strict=True)),
                "units": units, "checkpoint_every": body.checkpoint_every}
    return storage.create_job("study", body.model_dump(exclude_none=True), plan=job_plan, runs_new=runs_new,
                              episodes_total=total, max_attempts=settings.max_attempts)


def submit_sweep(storage: Storage, settings: Settings, body) -> dict:
    from .submit_sweep import submit_sweep as plan_and_create

    return plan_and_create(storage, settings, body, plan_units)


def submit_search(storage: Storage, settings: Settings, body) -> dict:
    from .submit_search import submit_search as plan_and_create

    return plan_and_create(storage, settings, body)


def submit_potential(storage: Storage, settings: Settings, body) -> dict:
    """A PotentialPresetJobCreate or PotentialConfigJobCreate: what POST /api/potential would answer, as a job
    (no run; the answer is the job's `result`)."""
    from .schemas.potential import DEFAULT_TRIALS

    cfg = build_train_config(body)
    ev = body.evaluation or EvaluationIn(trials=DEFAULT_TRIALS)
    if body.heavy:
        ev = ev.model_copy(update={"heavy": True})
    ec = build_eval(ev, cfg, prefix="evaluation")
    plan = {"config": cfg.to_dict(), "eval": eval_to_dict(ec)}
    return storage.create_job("potential", body.model_dump(exclude_none=True), plan=plan,
                              max_attempts=settings.max_attempts)


SUBMITTERS = {"train": submit_train, "evaluate": submit_evaluate, "study": submit_study, "sweep": submit_sweep,
              "search": submit_search, "potential": submit_potential}


_queue_lock = threading.Lock()  # the web process is the only submitter: the queue bound is exact


def submit(storage: Storage, settings: Settings, body) -> dict:
    with _queue_lock:
        limits.check_queue(storage, settings)  # 429 with Retry-After while the queue is full
        job = SUBMITTERS[body.kind](storage, settings, body)
    if body.kind in ("train", "study", "sweep"):
        # A new run never has a checkpoint: a directory under this id is left over from a database that
        # was deleted without its data dir, and resuming from it would skip the curve points that DB held.
        settings.files.delete_all(job.get("run_ids") or ([job["run_id"]] if job.get("run_id") else []))
    return job
