"""bench.learner_tuning: the tuning set's runs are the learner's own stacked runs, evaluated beside the planner."""

import dataclasses

import numpy as np

from bench import learner_tuning as T
from core.evaluation.evaluate import PLANNER, EvalConfig, eval_params, evaluate_baselines, evaluate_nets
from core.learning.config import LEARNERS, TrainConfig
from core.learning.learner import make_trainer

SMALL = dataclasses.replace(LEARNERS["paper"], hidden=(16,), batch_size=16, buffer_size=500, learning_starts=32,
                            num_envs=4)


def test_a_row_is_each_seeds_score_and_the_planner_on_the_same_trials():
    row = T.run_team("two", SMALL, episodes=8, trials=30, seeds=(100, 101))
    sc, tm = T.TUNING["two"]
    tr = make_trainer([TrainConfig(sc, tm, episodes=8, seed=s, learner=SMALL).validate() for s in (100, 101)]).run()
    want = [float(r.score.mean()) for r in evaluate_nets(tr.online, [tm, tm], sc, EvalConfig(trials=30))]
    assert row["scores"] == want and row["mean"] == np.mean(want)
    planner = evaluate_baselines(sc, tm, EvalConfig(trials=30, baselines=(PLANNER,)))[PLANNER].score.mean()
    assert row["planner"] == planner and row["margin"] == row["mean"] - (planner - 0.1)
    assert row["learner"]["algorithm"] == "paper" and row["cpu_seconds"] > 0


def test_bad_arguments_are_one_line_errors(capsys):
    assert T.main(["--learner", '{"lr": -1}']) == 2
    assert "learner.lr" in capsys.readouterr().err
    assert T.main(["--teams", "mixA,fig4-nh1"]) == 2
    assert "fig4-nh1" in capsys.readouterr().err
    for bad in ("0,100", "x", ""):  # the held-out seeds are refused, and what is not a list of integers
        assert T.main(["--seeds", bad]) == 2
        assert "--seeds" in capsys.readouterr().err


def test_planner_agreement_of_the_planner_itself_is_total():
    """bench.planner_agreement: a policy on the planner's own values agrees with it on every decision, loses
    nothing, and scores what the planner baseline scores on the same trials; a trained network is read too."""
    from bench import planner_agreement as A
    from core.potential.planner import planner_values

    sc, tm = T.TUNING["two"]
    plan = planner_values(eval_params(sc, [tm], EvalConfig(trials=30).validate(sc)))
    out = A.agreement(lambda s: plan.values(s.belief, s.t), sc, tm, trials=30)
    assert out["agree"] == 1.0 and out["regret"] == 0.0
    assert len(out["steps"]) == sc.horizon and all(s["gap"] >= 0 for s in out["steps"])
    planner = evaluate_baselines(sc, tm, EvalConfig(trials=30, baselines=(PLANNER,)))[PLANNER].score.mean()
    assert out["score"] == planner
    net = A.agreement(A.trained_values("two", SMALL, 100, 8), sc, tm, trials=30)
    assert 0.0 <= net["agree"] < 1.0 and net["regret"] > 0.0


def test_planner_agreement_bad_arguments_are_one_line_errors(capsys):
    from bench import planner_agreement as A

    assert A.main(["--team", "fig4-nh1"]) == 2 and "--team" in capsys.readouterr().err
    assert A.main(["--seed", "3"]) == 2 and "--seed" in capsys.readouterr().err
    assert A.main(["--learner", '{"lr": -1}']) == 2 and "learner.lr" in capsys.readouterr().err
