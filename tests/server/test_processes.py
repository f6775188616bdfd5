"""`htlab reproduce --workers N`: the plans' pieces on local worker processes give `pipeline.run`'s numbers
value for value, whatever the cut; the cut covers every run once and balances the processes."""

from __future__ import annotations

import math
from dataclasses import replace
from itertools import product

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from server_helpers import same_results

from core.experiments import pipeline
from core.learning.config import LearnerParams
from core.spec.specs import SpecError
from core.studies import catalog as studies
from server.cli import main
from server.executors import sizing
from server.executors.processes import run_plans

LP = LearnerParams(hidden=(16,), learning_starts=64, batch_size=16, buffer_size=2000)


@pytest.mark.slow
def test_worker_processes_give_the_numbers_of_one_process():
    plans = [studies.plan("fig4a", True, episodes=16, seeds=2, trials=20, learner=LP),
             studies.plan("fig7", True, episodes=8, seeds=1, trials=20, learner=LP)]
    refs = [pipeline.run(p) for p in plans]
    seen: list[tuple[int, int]] = []
    total = sum(p.total_episodes for p in plans)
    took: list[dict] = []
    got = run_plans(plans, 3, lambda done, t: seen.append((done, t)), pieces_out=took)  # fig4a is cut in two
    cut = sizing.local_pieces([g for p in plans for g in p.groups], 3)
    assert len(cut) > 2 and len(took) == len(cut) and all(t["seconds"] > 0 for t in took)
    assert sorted(t["runs"] for t in took) == sorted(len(p) for _, p in cut)
    for g, r in zip(got, refs, strict=True):
        same_results(g, r)
    assert seen[-1] == (total, total) and all(t == total for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)  # progress only moves forward


@pytest.mark.slow
def test_a_piece_that_raises_stops_the_run_with_its_error():
    p = studies.plan("fig4a", True, episodes=8, seeds=1, trials=20, learner=LP)
    g = p.groups[0]
    bad = replace(p, groups=[replace(g, eval=replace(g.eval, trials=-5))])  # fails in the worker, at evaluation
    with pytest.raises(SpecError, match="evaluation.trials"):
        run_plans([bad, p], 2)


def _groups(sizes: list[int], horizons: list[int]) -> list[pipeline.Group]:
    base = studies.plan("fig4a", True, episodes=10, seeds=max(sizes), trials=8).groups[0]
    out = []
    for i, (n, h) in enumerate(zip(sizes, horizons, strict=True)):
        g = base.part(slice(0, n))
        cfgs = [replace(c, scenario=replace(c.scenario, horizon=h)) for c in g.configs]
        out.append(pipeline.Group([f"g{i}/{lab}" for lab in g.labels], g.variants, g.seeds, cfgs, g.eval,
                                  g.with_baselines))
    return out


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 12), st.sampled_from([30, 90])), min_size=1, max_size=5),
       st.integers(1, 6))
def test_the_cut_covers_every_run_once_and_is_near_the_best(spec, workers):
    groups = _groups([n for n, _ in spec], [h for _, h in spec])
    cut = sizing.local_pieces(groups, workers)
    # every run once, each piece from one group, in the group's order
    for i, g in enumerate(groups):
        labels = [lab for j, p in cut if j == i for lab in p.labels]
        assert sorted(labels) == sorted(g.labels) and len(labels) == len(g)
        for j, p in cut:
            if j == i:
                start = g.labels.index(p.labels[0])
                assert p.labels == g.labels[start:start + len(p)]
    costs = [sizing.piece_cost(p) for _, p in cut]
    assert costs == sorted(costs, reverse=True)  # longest first
    # no other uniform cut is more than NEAR_BEST_LOCAL faster by the same estimate
    wall = sizing.makespan(costs, workers)
    for s in range(1, max(len(g) for g in groups) + 1):
        other = [sizing.piece_cost(p) for g in groups for p in g.stacks(s)]
        assert wall <= sizing.makespan(other, workers) * sizing.NEAR_BEST_LOCAL + 1e-9
    if workers == 1:  # one process: stacking is never dearer per run, so every group stays whole
        assert len(cut) == len(groups)


@settings(deadline=None)
@given(st.integers(1, 80), st.integers(1, 80))
def test_the_one_cut_gives_near_equal_stacks_of_at_most_n(size, n):
    """pipeline.stacks: the cut of Ray tasks, local worker processes and a server job's pieces alike."""
    g = _groups([1], [30])[0]
    g = pipeline.Group(list(map(str, range(size))), ["v"] * size, list(range(size)), g.configs * size, g.eval,
                       [False] * size)
    parts = g.stacks(n)
    lens = [len(p) for p in parts]
    assert sum(lens) == size and max(lens) <= n and max(lens) - min(lens) <= 1
    assert len(parts) == math.ceil(size / n)
    assert [lab for p in parts for lab in p.labels] == g.labels  # contiguous, in order, every run once
    assert pipeline.split(pipeline.Plan("p", [g]), n) == parts


@given(st.lists(st.floats(0.1, 100), min_size=1, max_size=7), st.integers(1, 3))
def test_makespan_is_greedy_longest_first(costs, workers):
    got = sizing.makespan(costs, workers)
    best = min(max(sum(c for c, w in zip(costs, a, strict=True) if w == k) for k in range(workers))
               for a in product(range(workers), repeat=len(costs)))
    assert best - 1e-9 <= got <= best * (4 / 3 - 1 / (3 * workers)) + 1e-9  # Graham's bound for LPT
    assert got >= max(max(costs), sum(costs) / workers) - 1e-9


def test_workers_must_be_a_positive_integer(capsys, tmp_path):
    with pytest.raises(SystemExit):
        main(["reproduce", "--quick", "--workers", "0", "--out", str(tmp_path)])
    assert "--workers: must be an integer >= 1, got '0'" in capsys.readouterr().err
