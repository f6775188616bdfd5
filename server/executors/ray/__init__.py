"""The `ray` executor: the same job queue, storage and API as `local`; the work runs as Ray tasks.

    htlab serve --executor ray [--ray-address ADDRESS] [--workers N]

How it works (docs/scaling.md has the operator's view), module by module:

* `cluster`: the server process is the Ray driver. With an address it connects to that cluster (`auto`,
  `HOST:6379`, `ray://HOST:10001`); without one it starts a local instance sized for a small machine
  (2 CPUs, no dashboard, a 200 MB object store). Ray's token authentication stays on. How many runs a task
  stacks (`task_size`, server/executors/sizing.py): auto sizes tasks from the measured stacking curve
  (`STACKING_CURVE`): one task per team x seed when the cluster has a CPU for each, else about one stack
  per CPU, as large as the curve keeps cheaper than waves of smaller ones (up to 64; docs/scaling.md).
  `HTLAB_RAY_RUNS_PER_TASK=N` fixes it. Runs are stacking-invariant (randomness is counter-based and keyed
  by each run's seed), so every split gives the curves and evaluations the local executor gives.
* `executor`: a dispatcher thread claims queued jobs from SQLite, up to `--workers` at once, and hands each
  to a `JobDriver` thread; it backs off, as a local worker does, while the database refuses writes.
* `driver`: the driver splits the job into *shares*, one Ray task each (a unit's runs in shares of
  `runs_per_task`; an evaluate job is one task), applies their messages to SQLite (the server stays the
  only writer of the database and of its checkpoint directory) and ends the job through the outcome
  function the local worker uses (server/executors/outcome.py).
* `tasks`: a task runs the local workers' job code (`server.jobs.units`, i.e. core.experiments.pipeline) through a
  `TaskContext`: each write becomes a message to the mailbox. A task on another node cannot write the
  server's disk: it checkpoints into a scratch directory of its own node and ships the files (state.pt +
  config.json, as bytes); the driver writes them where a local executor would have put them. A retried or
  resumed task gets the server's latest files back as task arguments.
* `stage_one`: a search's stage one, the compositions' potentials, as Ray tasks (a few per CPU), not in the
  driver.
* `mailbox`: the actor tasks post to, on the server's node; it restarts if it dies, and no message is lost
  (tasks keep what the driver has not acknowledged and post it again to a new instance).
* Cancel: every post returns the job's stop flag, so a task stops at its next round (cooperatively).
  Tasks not started yet are cancelled at once with `ray.cancel`; a running task that has not stopped
  within `cancel_grace` gets `ray.cancel` (KeyboardInterrupt in the task), then `ray.cancel(force=True)`
  (its worker is killed) after `kill_grace` more.
* A task whose worker or node dies (WorkerCrashedError, NodeDiedError, OutOfMemoryError, ...) is
  resubmitted from its runs' last shipped checkpoint, up to `task_retries` times; the job's note says so
  and `result.ray.retries` lists it. The other tasks keep running. A task that raises (a bug, a bad
  checkpoint) fails the job with that one-line error, as a local worker would.
* `stop()`: the tasks are told to shut down (checkpoint, ship, return); the jobs go back to the queue
  without using an attempt; then the mailbox is killed and a Ray instance we started is shut down.

Imports `ray` at once on purpose: without the extra, `create_executor("ray")` reports how to install it.
"""

import ray  # noqa: F401  (first: without Ray, importing this package fails here, by name)

from .cluster import (
                      STACKING_CURVE,
                      auto_runs_per_task,
                      cluster_cpus,
                      connect,
                      runs_per_task_option,
                      stack_cost,
                      task_size,
)
from .driver import JobDriver, Share, TaskFailed
from .executor import RayExecutor
from .mailbox import Inbox, Mailbox, Poster, epoch_of, new_mailbox
from .tasks import TaskContext, failure_kind, run_share, task_error

__all__ = ["STACKING_CURVE", "stack_cost", "task_size",
           "Inbox", "JobDriver", "Mailbox", "Poster", "RayExecutor", "Share", "TaskContext", "TaskFailed",
           "auto_runs_per_task", "cluster_cpus", "connect", "epoch_of", "failure_kind", "new_mailbox", "run_share",
           "runs_per_task_option", "task_error"]
