"""`htlab bench --only`: the sections asked for, a one-line error for an unknown one; the 16-core projection of
the fig4a section is the stacking curve's estimate (bench/server_bench.py)."""

from __future__ import annotations

import pytest

from bench import server_bench
from core.studies import catalog
from server.cli import main
from server.executors import sizing


def test_an_unknown_section_is_a_one_line_error(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "--only", "rollout,nope"])
    err = capsys.readouterr().err
    assert ("--only: must be sections among rollout, training, sweep, potential, planner, learners, curves, load, "
            "fig4a") in err


def test_the_projection_is_the_cut_s_estimated_wall_time():
    plan = catalog.plan("fig4a", False)  # 15 runs of one stack
    one_run = sizing.piece_cost(plan.groups[0].part(slice(0, 1)))
    assert server_bench.estimate(16) == pytest.approx(one_run)  # 15 pieces of one run on 16 workers: one run's time
    assert server_bench.estimate(32) == server_bench.estimate(16)  # no run left for more workers
    two = server_bench.estimate(2)
    cut = sizing.local_pieces(plan.groups, 2)
    assert two == pytest.approx(max(sizing.piece_cost(p) for _, p in cut))  # two stacks side by side
    assert server_bench.estimate(1) > two > server_bench.estimate(4) > server_bench.estimate(16)
