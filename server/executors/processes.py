"""`htlab reproduce --workers N` (and `htlab sweep`, `htlab search`, `htlab train --seeds`): the plans' runs in
N worker processes on this machine; `run_potentials`: a search's stage one on them.

`run_plans(plans, workers, progress)` returns, for each plan, what `core.experiments.pipeline.run(plan)` returns, value
for value: the plans' groups are cut into pieces (`sizing.local_pieces`: each group whole when that keeps
the processes busy, else cut into near-equal stacks) and every piece runs through `run_piece` (the piece
runner Ray tasks share: `core.experiments.pipeline.run_group`, the code `pipeline.run` runs for a whole
group) in a spawned process on one torch thread. Runs are stacking-invariant, so the cut and the order change no number
(tests/server/test_processes.py). Pieces of different plans share the processes, so a short study does not
wait for a long one to finish.

Each process posts its episodes after every round to a queue, which feeds `progress(done, total)`. A piece
that raises stops the whole run with its error (the other processes are terminated); so does a process
that dies, and Ctrl-C.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue as queue_mod
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace

from core.experiments import pipeline

from .sizing import local_pieces, piece_cost

_posts = None  # in a worker process: the queue its pieces post progress to


def default_workers() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _init(posts) -> None:
    global _posts
    import torch

    torch.set_num_threads(1)  # small networks: the parallelism is the processes (as with Ray tasks)
    _posts = posts


def run_piece(piece: pipeline.Group, baselines, post: Callable[[int], None], *,
              check_stop: Callable[[], None] | None = None, hooks: pipeline.Hooks | None = None) -> dict[str, dict]:
    """One piece of a plan (a stack of one group's runs), the code every executor runs for it (these worker
    processes, Ray tasks: ray_study.train_piece): `pipeline.run_group` on one torch thread, posting the
    episodes its runs have done after every round (`post(n)`, resumed episodes included), stopping where
    `check_stop` raises. `hooks` add what a caller keeps (htlab train: checkpoints, resume)."""
    import torch

    torch.set_num_threads(1)  # tiny networks: the parallelism is the pieces side by side
    base = hooks or pipeline.Hooks()

    def on_round(trainer, rows) -> None:
        if base.on_round:
            base.on_round(trainer, rows)
        post(sum(min(trainer.episodes_done, c.episodes) for c in piece.configs))

    return pipeline.run_group(piece, replace(base, on_round=on_round, check_stop=check_stop or base.check_stop),
                              baselines)


def _run_piece(key: int, piece: pipeline.Group, baselines, hooks_for=None) -> tuple[dict[str, dict], float]:
    t0 = time.monotonic()
    result = run_piece(piece, baselines, lambda n: _posts.put((key, n)),
                       hooks=None if hooks_for is None else hooks_for(piece))
    return result, time.monotonic() - t0


def run_plans(plans: list[pipeline.Plan], workers: int, progress=None, tick: float = 0.2,
              pieces_out: list | None = None, hooks_for=None,
              on_done: Callable[[int, dict[str, dict]], None] | None = None) -> list[dict[str, dict]]:
    """Every plan's runs on `workers` processes -> one `pipeline.run` result per plan, in plan order.
    `pieces_out` (a list) gets one entry per piece: its plan, runs, estimated cost and seconds taken.
    `on_done(i, results)` hears each piece's runs as it finishes (plan i's labels; reproduce keeps them).
    `hooks_for(piece) -> pipeline.Hooks` (picklable: a module-level function or a partial of one) adds the
    caller's hooks to every piece in its process (htlab train: checkpoints to its runs' directories)."""
    groups = [(i, g) for i, p in enumerate(plans) for g in p.groups]
    pieces = [(groups[j][0], piece) for j, piece in local_pieces([g for _, g in groups], workers)]
    total = sum(p.total_episodes for p in plans)
    ctx = mp.get_context("spawn")  # torch and numba in a forked child are not safe
    posts = ctx.Queue()
    done = [0] * len(pieces)
    out: list[dict] = [{} for _ in plans]
    reported = 0
    pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(pieces))), mp_context=ctx,
                               initializer=_init, initargs=(posts,))
    try:
        futures = {pool.submit(_run_piece, k, piece, plans[i].baselines, hooks_for): k
                   for k, (i, piece) in enumerate(pieces)}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, timeout=tick, return_when=FIRST_COMPLETED)
            _drain(posts, done)
            for f in finished:
                k = futures[f]
                try:
                    result, seconds = f.result()
                except BrokenProcessPool:
                    raise RuntimeError(f"htlab reproduce: a worker process died running "
                                       f"{', '.join(pieces[k][1].labels)}") from None
                i, piece = pieces[k]
                out[i].update(result)
                if on_done is not None:
                    on_done(i, result)
                if pieces_out is not None:
                    pieces_out.append({"plan": plans[i].name, "runs": len(piece), "first": piece.labels[0],
                                       "estimate": piece_cost(piece), "seconds": round(seconds, 2)})
                done[k] = sum(c.episodes for c in piece.configs)
            now = sum(done)
            if progress is not None and now > reported:
                progress(now, total)
                reported = now
    except BaseException:
        for p in list(getattr(pool, "_processes", {}).values()):  # do not wait for running pieces
            p.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return [{label: out[i][label] for g in p.groups for label in g.labels} for i, p in enumerate(plans)]


def _drain(posts, done: list[int]) -> None:
    while True:
        try:
            k, n = posts.get_nowait()
        except queue_mod.Empty:
            return
        done[k] = max(done[k], n)


# ------------------------------------------------------------------------------ a search's stage one
SOLVES_PER_WORKER = 4  # compositions in about this many pieces per process (solves differ in cost)


def _solve(space: dict, comps: list) -> list[dict]:
    from core.experiments import search
    from core.experiments.search_space import SearchSpace

    score = search.Scorer(SearchSpace.from_dict(space))
    return [score(tuple(tuple(a) for a in c)) for c in comps]


def run_potentials(space, comps: list, workers: int, progress=None) -> list[dict]:
    """`htlab search --workers N`'s stage one: the potential and planner of each composition
    (core.experiments.search.Scorer, as in one process), computed in pieces on `workers` spawned processes.
    `progress(done, total)`."""
    chunks = [comps[sl] for sl in pipeline.stacks(len(comps), -(-len(comps) // (SOLVES_PER_WORKER * workers)))]
    out: list[list[dict] | None] = [None] * len(chunks)
    ctx = mp.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(chunks))), mp_context=ctx, initializer=_init,
                               initargs=(ctx.Queue(),))
    try:
        futures = {pool.submit(_solve, space.to_dict(), [list(map(list, c)) for c in chunk]): i
                   for i, chunk in enumerate(chunks)}
        for f in as_completed(futures):
            try:
                out[futures[f]] = f.result()
            except BrokenProcessPool:
                raise RuntimeError("htlab search: a worker process died solving potentials") from None
            if progress is not None:
                progress(sum(len(chunks[i]) for i, r in enumerate(out) if r is not None), len(comps))
    except BaseException:
        for p in list(getattr(pool, "_processes", {}).values()):
            p.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return [v for chunk in out for v in chunk]

