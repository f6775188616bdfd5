"""`htlab reproduce --executor ray [--ray-address ADDRESS]`: a study plan's runs as Ray tasks.

`run_plan_on_ray(plan, progress, address)` returns what `core.studies.catalog.run(plan, progress)` returns,
for the same seeds, value for value: the plan's groups are cut into pieces of at most `runs_per_task` runs
(core.experiments.pipeline.split, the one cut: near-equal stacks; default auto: one task per team x seed
when the cluster has CPUs for them, else a few runs stacked per task; a number or `auto` in
HTLAB_RAY_RUNS_PER_TASK), and each task runs its piece through the piece runner every executor shares
(processes.run_piece: core.experiments.pipeline.run_group, the code `studies.run` runs for a whole group):
trained stacked, evaluated on the group's protocol, the baselines beside the lowest seed of each variant.
Runs are stacking-invariant (counter-based randomness keyed by seed; every team is evaluated on the same
trial keys), so the split does not change any number.

Tasks post their episode counts to the mailbox (server/executors/ray/mailbox.py), which feeds `progress`.
A task whose worker or node dies is run again from the start (up to 2 more times; reproduce keeps no
checkpoints), with a warning on stderr; one whose code raises stops the study with that error.
Importing this module does not need Ray; calling `run_plan_on_ray` without it exits with a one-line hint.
"""

from __future__ import annotations

import contextlib
import sys
import uuid

from core.experiments import pipeline

INSTALL_HINT = "htlab reproduce: --executor ray needs Ray: pip install 'htlab[ray]'"
RETRIES = 2
_remote = None


class _Stop(pipeline.Stopped):
    pass


def train_piece(piece: pipeline.Group, baselines, job_key: str, task_key: str, mailbox) -> dict[str, dict] | None:
    """One task: the piece runner every executor shares (processes.run_piece), posting the episodes done
    after every round to the mailbox. Returns {label: {"curve", "trials", ["baselines", "report"]}}, or None
    when told to stop."""
    from .processes import run_piece
    from .ray.mailbox import Poster

    poster = Poster(mailbox, job_key, task_key)

    def check_stop() -> None:
        if poster.flag:
            raise _Stop

    try:
        return run_piece(piece, baselines, lambda n: poster.post("progress", n), check_stop=check_stop)
    except _Stop:
        return None


def _task():
    global _remote
    if _remote is None:
        import ray

        _remote = ray.remote(num_cpus=1, max_retries=0)(train_piece)
    return _remote


def pieces(plan: pipeline.Plan, runs_per_task: int | None, cpus: float = 1.0) -> list[pipeline.Group]:
    """The plan's runs cut into tasks, in plan order (None: sized from the stacking curve, ray.cluster.task_size)."""
    from .ray.cluster import task_size

    return pipeline.split(plan, task_size([len(g) for g in plan.groups], cpus, runs_per_task))


def run_plan_on_ray(plan: pipeline.Plan, progress=None, address: str | None = None,
                    runs_per_task: int | str | None = None, tick: float = 0.2) -> dict[str, dict]:
    """`core.studies.catalog.run(plan, progress)`, one Ray task per piece of runs. `progress(done, total)`."""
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
    parts = pieces(plan, rx.runs_per_task_option(runs_per_task), rx.cluster_cpus())
    total = plan.total_episodes
    job_key = f"reproduce-{plan.name}-{uuid.uuid4().hex[:8]}"
    mailbox = rx.new_mailbox()
    inbox = rx.Inbox(mailbox, job_key, rx.epoch_of(mailbox))
    task = _task()
    refs: dict = {}
    tries = [0] * len(parts)
    done = [0] * len(parts)
    results: list[dict | None] = [None] * len(parts)

    def submit(i: int) -> None:
        inbox.forget(f"{i}:{tries[i] - 1}")
        inbox.track(f"{i}:{tries[i]}")
        ref = task.options(name=f"htlab-{plan.name}-task{i}").remote(parts[i], plan.baselines, job_key,
                                                                     f"{i}:{tries[i]}", mailbox)
        refs[ref] = i

    def lost(i: int, e: BaseException) -> None:
        what = f"ray task {i + 1}/{len(parts)} ({', '.join(parts[i].labels)})"
        if tries[i] >= RETRIES:
            raise RuntimeError(f"{what} lost {tries[i] + 1} times: {rx.one_line(e)}") from None
        tries[i] += 1
        done[i] = 0
        print(f"htlab reproduce: {what} lost ({rx.one_line(e)[:200]}); retry {tries[i]} of {RETRIES} from the start",
              file=sys.stderr, flush=True)
        submit(i)

    reported = 0
    try:
        for i in range(len(parts)):
            submit(i)
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=tick)
            if ready:
                ready, _ = ray.wait(list(refs), num_returns=len(refs), timeout=0)
            for task_key, _kind, n in inbox.take(tick):
                done[int(task_key.split(":")[0])] = n
            for ref in ready:
                i = refs.pop(ref)
                try:
                    results[i] = ray.get(ref)
                    done[i] = sum(c.episodes for c in parts[i].configs)
                except ray.exceptions.RayTaskError as e:
                    raise rx.task_error(e) from None
                except ray.exceptions.RayError as e:
                    lost(i, e)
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
