"""How large the stacks are that run side by side: Ray tasks on a cluster's CPUs (`task_size`,
server/executors/ray), the local worker processes of `htlab reproduce --workers N` (`local_pieces`,
server/executors/processes.py) and a server job's pieces on the local workers (server/executors/farm.py).
All read the measured stacking curve below, and all cut a group the one way, `core.experiments.pipeline.stacks`
(near-equal stacks of at most s runs).

Runs are stacking-invariant (core.learning.learner: a run stacked with others gets bitwise the curve it gets alone),
so every cut gives the same numbers; only the wall time depends on it.
"""

from __future__ import annotations

import heapq
import math

from core.experiments import pipeline

# ------------------------------------------------------------------------------ the stacking curve
# The stacking curve (`htlab bench`, docs/performance.md "Stacking curve"): time of one training round of
# s runs stacked in one Trainer on one core, as a multiple of one run's round (teams of 4 agents, 8 houses).
# Per run it falls from 1 (alone) to about 0.4 (64 stacked), nearly flat from 16 on. Measured after issue
# 16's fused learner step: `htlab bench --quick`, median of 2 runs (docs/performance.md, "Fused step").
STACKING_CURVE: dict[int, float] = {1: 1.0, 4: 2.0, 16: 5.9, 64: 25.5}
MAX_STACK = max(STACKING_CURVE)  # auto never stacks more runs than this in one task (memory: ~50 MB a run)
NEAR_BEST = 1.05  # sizes within 5% of the best estimate count as equal; the smallest (most tasks) wins


def stack_cost(s: int, curve: dict[int, float] | None = None) -> float:
    """Round time of s stacked runs / one run's: the curve interpolated log-log between its points,
    linear (a flat per-run cost) beyond the last."""
    curve = curve or STACKING_CURVE
    pts = sorted(curve.items())
    if s <= pts[0][0]:
        return pts[0][1] * s / pts[0][0]
    for (s0, c0), (s1, c1) in zip(pts, pts[1:], strict=False):
        if s <= s1:
            return c0 * math.exp(math.log(c1 / c0) * math.log(s / s0) / math.log(s1 / s0))
    s_last, c_last = pts[-1]
    return c_last * s / s_last


def auto_runs_per_task(runs: int, cpus: float, curve: dict[int, float] | None = None) -> int:
    """How many of a job's `runs` (all its units' runs together) one Ray task stacks, from the stacking curve:
    the size s that minimises the job's estimated wall time, waves(s) x stack_cost(s), where the job's
    ceil(runs / s) tasks run ceil(tasks / cpus) waves deep on the cluster's CPUs, one task per CPU. So
    with at least as many CPUs as runs every run is its own task (stacking would only lengthen the one
    wave); with more runs than CPUs, about one stack per CPU (cpus stacks of runs / cpus), as big as the
    curve keeps cheaper than running waves of smaller ones, up to MAX_STACK."""
    runs, n_cpu = max(1, int(runs)), max(1, int(cpus))
    best = {}
    for s in range(1, min(runs, MAX_STACK) + 1):
        waves = math.ceil(math.ceil(runs / s) / n_cpu)
        best[s] = waves * stack_cost(s, curve)
    low = min(best.values())
    return min(s for s, v in best.items() if v <= low * NEAR_BEST)


def task_size(unit_sizes: list[int], cpus: float, runs_per_task: int | None = None) -> int:
    """Runs per task for a job whose units have these many runs: `runs_per_task` if set, else
    `auto_runs_per_task` of all the job's runs (the units share the cluster). Each unit is then cut into
    tasks of at most this many runs (a task stacks runs of one unit only)."""
    return runs_per_task or auto_runs_per_task(sum(unit_sizes), cpus)



# ------------------------------------------------------------------------------ local worker processes
HOUSE_OFFSET = 2.5  # an agent-step costs about houses + 2.5 (below)
NEAR_BEST_LOCAL = 1.01  # local pieces: within 1% of the best estimate (a minute of a 30-minute run)


def run_cost(c) -> float:
    """A run's training work: episodes x horizon x agents agent-steps, each costing about houses + 2.5.
    The per-house part is the belief (houses x demands x levels per agent, updated each step) and the
    network input of that size; the constant is the rest of a step. Measured (docs/performance.md,
    "reproduce"): one `reproduce --full` worker trained Fig. 5b (8 houses) at 24 800 agent-steps/s and the
    3-house studies at 47 000: 1.9x, as (8 + 2.5) / (3 + 2.5) says."""
    return float(c.episodes * c.scenario.horizon * len(c.team.agents) * (c.scenario.houses + HOUSE_OFFSET))


def piece_cost(g: pipeline.Group) -> float:
    """Estimated time of training a piece stacked, in units of one agent-step of a run alone."""
    return stack_cost(len(g)) / len(g) * sum(run_cost(c) for c in g.configs)


def makespan(costs: list[float], workers: int) -> float:
    """Longest-first list scheduling on `workers` processes (what a pool fed in that order does)."""
    loads = [0.0] * max(1, workers)
    for c in sorted(costs, reverse=True):
        heapq.heapreplace(loads, loads[0] + c)
    return max(loads)


def local_pieces(groups: list[pipeline.Group], workers: int) -> list[tuple[int, pipeline.Group]]:
    """The groups cut for `workers` processes, as (index of the group, piece): the largest stack size s (at
    most MAX_STACK) whose estimated wall time (`makespan` of the pieces' `piece_cost`) is within
    NEAR_BEST_LOCAL of the best over every s (a piece more costs a process nothing: they are started once).
    So a machine with a CPU per group runs each group whole, and a large group is cut only when that
    balances the processes. Longest first, the order to feed a pool in."""
    biggest = min(MAX_STACK, max((len(g) for g in groups), default=1))
    cut = {s: [(i, p) for i, g in enumerate(groups) for p in g.stacks(s)] for s in range(1, biggest + 1)}
    wall = {s: makespan([piece_cost(p) for _, p in ps], workers) for s, ps in cut.items()}
    low = min(wall.values())
    s = max(s for s, v in wall.items() if v <= low * NEAR_BEST_LOCAL)
    return sorted(cut[s], key=lambda ip: piece_cost(ip[1]), reverse=True)
