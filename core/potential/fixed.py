"""The exact value of a fixed policy by the optimum's own backups (core.potential.exact): a joint
action held every step, a table of joint actions per (t, state), or uniformly random joint actions.
The tests hold every such value below the optimum's, state by state."""

from __future__ import annotations

import time

import numpy as np

from core.potential.exact import Problem, Solution, one_thread


def evaluate(problem: Problem, policy: np.ndarray | str) -> Solution:
    """Exact value of a fixed policy by the same backups: a joint action [n] held every step,
    a table [h, S] of joint action indices, or "random" (uniform joint action each step)."""
    with one_thread():
        return _evaluate(problem, policy)


def _evaluate(problem: Problem, policy: np.ndarray | str) -> Solution:
    t0, c0 = time.perf_counter(), time.process_time()
    S, H = problem.states, problem.scenario.horizon
    _, rep, leaf_of = problem.leaves
    if isinstance(policy, str):
        if policy != "random":
            raise ValueError(f"policy: unknown {policy!r}")
        weight = np.bincount(leaf_of, minlength=len(rep)) / len(leaf_of)
        table = None
    else:
        policy = np.asarray(policy)
        if policy.ndim == 1:  # one joint action held throughout
            a = int(np.ravel_multi_index(tuple(policy), (problem.scenario.houses,) * len(policy)))
            table = np.full((H, S), a)
        else:
            table = policy
    V = np.zeros(S)
    for t in reversed(range(H)):
        W = problem.target(V, t)
        new = np.zeros(S)
        leaf_t = None if table is None else leaf_of[table[t]]
        for leaf, Q in problem.backup(W):
            new += weight[leaf] * Q if table is None else np.where(leaf_t == leaf, Q, 0.0)
        V = new
    return Solution(problem, V, None, time.perf_counter() - t0, time.process_time() - c0)
