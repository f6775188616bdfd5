"""`htlab reproduce --executor ray [--ray-address ADDRESS]`: a study plan's runs as Ray tasks.

`run_plan_on_ray(plan, progress, address)` returns what `core.studies.run(plan, progress)` returns, for the
same seeds, value for value: each group of the plan is cut into shares of `runs_per_task` runs (default auto: one
task per team x seed when the cluster has CPUs for them, else a few runs stacked per task; a number or
`auto` in HTLAB_RAY_RUNS_PER_TASK), each trained stacked in its own Trainer and evaluated on the group's
protocol. Runs are stacking-invariant (counter-based randomness keyed by seed; every team
is evaluated on the same trial keys), so the split does not change any number. The baselines are
evaluated, as `studies.run` does, beside the lowest seed of each variant.

Tasks post their episode counts to a mailbox actor (server.executors.ray.Mailbox), which feeds `progress`.
A task whose worker or node dies is run again from the start (up to 2 more times; reproduce keeps no
checkpoints), with a warning on stderr; one whose code raises stops the study with that error.
Importing this module does not need Ray; calling `run_plan_on_ray` without it exits with a one-line hint.
"""

from __future__ import annotations

import contextlib
import sys
import uuid
from dataclasses import replace

from core import studies
from core.evaluation import evaluate_baselines, evaluate_nets
from core.learner import Trainer

INSTALL_HINT = "htlab reproduce: --executor ray needs Ray: pip install 'htlab[ray]'"
RETRIES = 2
_remote = None


def train_share(configs, labels, scenario, eval_cfg, baselines: list[bool], job_key: str, task_key: str,
                mailbox) -> dict[str, dict] | None:
    """One task: train `configs` stacked, evaluate them on the group's trials (and the baselines where asked).
    Returns {label: {"curve", "trials", ["baselines"]}}, or None when told to stop."""
    import torch

    from .ray import Poster

    torch.set_num_threads(1)
    poster = Poster(mailbox, job_key, task_key)
    trainer = Trainer(configs)
    done = 0
    while not trainer.finished:
        done += sum(len(r) for r in trainer.run_round())
        if poster.post("progress", done):
            return None
    trials = evaluate_nets(trainer.online, [c.team for c in configs], scenario, eval_cfg)
    out = {}
    for k, label in enumerate(labels):
        out[label] = {"curve": trainer.curves[k], "trials": trials[k]}
        if baselines[k]:
            out[label]["baselines"] = evaluate_baselines(scenario, configs[k].team,
                                                         replace(eval_cfg, baselines=studies.BASELINES_SHOWN))
    return out


def _task():
    global _remote
    if _remote is None:
        import ray

        _remote = ray.remote(num_cpus=1, max_retries=0)(train_share)
    return _remote


def shares(plan: studies.StudyPlan, runs_per_task: int | None, cpus: float = 1.0) -> list[dict]:
    """The plan's runs cut into tasks, in plan order (None: `auto_runs_per_task` of server.executors.ray);
    `baselines` marks the lowest seed of each group, like core.studies.run."""
    from .ray import auto_runs_per_task

    out = []
    for g in plan.groups:
        n = runs_per_task or auto_runs_per_task(len(g.configs), cpus)
        first = min(g.seeds)
        for i in range(0, len(g.configs), n):
            sl = slice(i, i + n)
            out.append({"labels": g.labels[sl], "configs": g.configs[sl], "eval": g.eval,
                        "baselines": [s == first for s in g.seeds[sl]]})
    return out


def run_plan_on_ray(plan: studies.StudyPlan, progress=None, address: str | None = None,
                    runs_per_task: int | str | None = None, tick: float = 0.2) -> dict[str, dict]:
    """`core.studies.run(plan, progress)`, one Ray task per share of runs. `progress(done, total)`."""
    try:
        import ray

        from . import ray as rx
    except ModuleNotFoundError as e:
        if e.name == "ray":
            raise SystemExit(INSTALL_HINT) from None
        raise
    try:
        rx.connect(address)
    except RuntimeError as e:
        raise SystemExit(f"htlab reproduce: --ray-address: {e}") from None
    parts = shares(plan, rx.runs_per_task_option(runs_per_task), rx.cluster_cpus())
    total = plan.total_episodes
    job_key = f"reproduce-{plan.name}-{uuid.uuid4().hex[:8]}"
    mailbox = rx.new_mailbox()
    task = _task()
    refs: dict = {}
    tries = [0] * len(parts)
    done = [0] * len(parts)
    results: list[dict | None] = [None] * len(parts)

    def submit(i: int) -> None:
        p = parts[i]
        ref = task.options(name=f"htlab-{plan.name}-task{i}").remote(
            p["configs"], p["labels"], plan.spec.scenario, p["eval"], p["baselines"], job_key, f"{i}:{tries[i]}",
            mailbox)
        refs[ref] = i

    reported = 0
    try:
        for i in range(len(parts)):
            submit(i)
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=tick)
            if ready:
                ready, _ = ray.wait(list(refs), num_returns=len(refs), timeout=0)
            for task_key, (_kind, n) in ray.get(mailbox.take.remote(job_key)):
                i, t = map(int, task_key.split(":"))
                if t == tries[i]:
                    done[i] = n
            for ref in ready:
                i = refs.pop(ref)
                try:
                    results[i] = ray.get(ref)
                    done[i] = sum(c.episodes for c in parts[i]["configs"])
                except ray.exceptions.RayTaskError as e:
                    raise rx.task_error(e) from None
                except ray.exceptions.RayError as e:
                    if tries[i] >= RETRIES:
                        raise RuntimeError(f"ray task {i + 1}/{len(parts)} ({', '.join(parts[i]['labels'])}) "
                                           f"lost {tries[i] + 1} times: {rx.one_line(e)}") from None
                    tries[i] += 1
                    done[i] = 0
                    print(f"htlab reproduce: ray task {i + 1}/{len(parts)} ({', '.join(parts[i]['labels'])}) "
                          f"lost ({rx.one_line(e)[:200]}); retry {tries[i]} of {RETRIES} from the start",
                          file=sys.stderr, flush=True)
                    submit(i)
            now = sum(done)
            if progress is not None and now > reported:
                progress(now, total)
                reported = now
    finally:
        if refs:  # Ctrl-C or an error: stop the rest (flag first, then the hammer)
            with contextlib.suppress(Exception):
                ray.get(mailbox.flag.remote(job_key, "cancel"), timeout=5)
            for ref in refs:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
        with contextlib.suppress(Exception):
            ray.kill(mailbox)
    out: dict[str, dict] = {}
    for r in results:
        out.update(r or {})
    return {label: out[label] for g in plan.groups for label in g.labels}
