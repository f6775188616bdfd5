"""Evaluation protocol: same trials for team and baselines, summaries, options."""

import numpy as np
import pytest

from core.evaluation.evaluate import EvalConfig, eval_params, evaluate_baselines, mean_ci, summarize, trial_keys
from core.model import env
from core.spec import presets


def test_baselines_run_on_the_same_trials():
    p = presets.get_preset("disaster-relief")
    cfg = EvalConfig(trials=200).validate(p.scenario)
    params = eval_params(p.scenario, [p.team, p.team], cfg)
    keys = trial_keys(cfg, 2)
    s0 = env.reset(keys, params)
    np.testing.assert_array_equal(s0.levels[:200], s0.levels[200:])  # trial i is the same for every team


def test_summary_statistics():
    rng = np.random.default_rng(0)
    score = rng.normal(3, 2, size=4000)
    comp = np.where(rng.random(4000) < 0.8, rng.integers(1, 30, 4000), -1)
    s = summarize(score, comp, comp < 0)
    assert s["ci95"][0] < 3 < s["ci95"][1]
    assert s["failure_rate"] == pytest.approx(0.2, abs=0.03)
    assert s["completed"] == pytest.approx(0.8, abs=0.03)
    m, sd, lo, hi = mean_ci(np.array([1.0, 2.0, 3.0]))
    assert m == 2 and sd == 1 and lo < 2 < hi


def test_options_change_the_protocol():
    p = presets.get_preset("disaster-relief")
    base = evaluate_baselines(p.scenario, p.team, EvalConfig(trials=300, baselines=("stay",)))["stay"]
    heavy = evaluate_baselines(p.scenario, p.team, EvalConfig(trials=300, heavy=True, baselines=("stay",)))["stay"]
    event = evaluate_baselines(p.scenario, p.team, EvalConfig(trials=300, sudden_event=10, deadline=30,
                                                              baselines=("stay",)))["stay"]
    assert heavy.score.mean() < base.score.mean()
    assert (event.completion_step[event.completion_step >= 0] >= 10).all()
    assert event.failed.mean() > base.failed.mean()


def test_auxiliary_houses_start_at_max_in_evaluation_only():
    p = presets.get_preset("disaster-relief-aux")
    cfg = EvalConfig(trials=10).validate(p.scenario)
    s = env.reset(trial_keys(cfg, 1), eval_params(p.scenario, [p.team], cfg))
    assert (s.levels[:, -2:, :] == p.scenario.levels - 1).all()
    train = env.make_params(p.scenario, p.team, 10)
    assert (env.reset(trial_keys(cfg, 1), train).levels[:, -2:, :] == 0).all()
    off = EvalConfig(trials=10, auxiliary=False).validate(p.scenario)
    assert (env.reset(trial_keys(off, 1), eval_params(p.scenario, [p.team], off)).levels[:, -2:] == 0).all()


def test_bad_evaluation_options_name_the_field():
    from core.spec.specs import SpecError

    p = presets.get_preset("disaster-relief")
    for kw, name in [({"trials": 0}, "trials"), ({"sudden_event": 99}, "sudden_event"),
                     ({"baselines": ("oracle",)}, "baselines")]:
        with pytest.raises(SpecError, match=name):
            EvalConfig(**kw).validate(p.scenario)


def test_optimum_runs_beside_the_baselines_with_its_potential_and_fractions():
    from core.evaluation.evaluate import OPTIMUM, TrialResults, report

    p = presets.get_preset("fig4-nh0")
    cfg = EvalConfig(trials=400)
    base = evaluate_baselines(p.scenario, p.team, cfg)
    assert list(base) == ["random", "stay", "worst", OPTIMUM, "planner"]  # the default set, planner last
    team = TrialResults(base["stay"].score + 0.5, base["stay"].completion_step, base["stay"].failed)
    r = report(team, base)
    pot = r["potential"]
    assert pot["method"] == "exact" and pot["states"] == 25**3 and pot["start"] == "random"
    assert round(pot["value"], 2) == 10.10 and pot["seconds"] > 0
    assert set(r["baselines"][OPTIMUM]) == set(r["baselines"]["stay"])  # same fields as the other baselines
    assert set(r["baselines"]["planner"]) == set(r["baselines"]["stay"])
    assert r["baselines"]["random"]["potential_fraction"] == pytest.approx(0.0, abs=1e-12)
    assert r["baselines"][OPTIMUM]["potential_fraction"] == pytest.approx(1.0, abs=1e-12)
    o, rnd = base[OPTIMUM].score.mean(), base["random"].score.mean()
    assert r["team"]["potential_fraction"] == pytest.approx((team.score.mean() - rnd) / (o - rnd))
    assert 0.0 <= pot["shared_first"] <= 1.0 and len(pot["shared_episode_by_level"]) == p.scenario.levels
    assert pot["starts"]["heavy"]["value"] < pot["starts"]["random"]["value"]
    again = evaluate_baselines(p.scenario, p.team, cfg)[OPTIMUM]
    assert again.potential["cached"] and again.potential["value"] == pot["value"]
    np.testing.assert_array_equal(again.score, base[OPTIMUM].score)  # same trials, same draws


def test_heavy_evaluation_takes_the_heavy_value():
    from core.evaluation.evaluate import OPTIMUM

    p = presets.get_preset("fig4-nh0")
    res = evaluate_baselines(p.scenario, p.team, EvalConfig(trials=50, heavy=True, baselines=(OPTIMUM,)))[OPTIMUM]
    assert res.potential["start"] == "heavy" and round(res.potential["value"], 2) == 6.27


def test_potential_fraction_is_null_without_random_or_optimum():
    from core.evaluation.evaluate import report

    p = presets.get_preset("firefighting-classic")
    base = evaluate_baselines(p.scenario, p.team, EvalConfig(trials=50, baselines=("stay", "optimum")))
    r = report(base["stay"], base)
    assert r["team"]["potential_fraction"] is None and r["baselines"]["optimum"]["potential_fraction"] is None
    assert "potential" in r
    r = report(base["stay"], {"stay": base["stay"]})
    assert "potential" not in r and r["team"]["potential_fraction"] is None


def test_beyond_the_budget_the_optimum_is_the_labelled_heuristic():
    from core.evaluation.evaluate import OPTIMUM
    from core.spec.presets import DISASTER_RELIEF, uniform_team
    from core.spec.specs import ScenarioSpec

    sc = ScenarioSpec(**{**{f: getattr(DISASTER_RELIEF, f) for f in ("levels", "horizon", "discount")},
                         "houses": 5, "horizon": 6})
    res = evaluate_baselines(sc, uniform_team(2), EvalConfig(trials=60, baselines=(OPTIMUM,)))[OPTIMUM]
    pot = res.potential
    assert pot["method"] == "heuristic" and pot["states"] == 25**5 and "starts" not in pot
    assert pot["value"] == pytest.approx(res.score.mean())
    assert "bound" in pot["note"] and "not" in pot["note"]


def _rollouts(protocol: dict):
    """The same trials of `stay` and random under the scenario's system_w (0.4) and under system_w = 0."""
    from dataclasses import replace

    p = presets.get_preset("fig4-nh1")
    cfg = EvalConfig(trials=400, baselines=("stay", "random"), **protocol)
    partial = evaluate_baselines(p.scenario, p.team, cfg)
    only = evaluate_baselines(replace(p.scenario, system_w=0.0).validate(), p.team, cfg)
    return p.scenario, partial, only


def test_completion_only_score_is_a_rollout_with_system_w_0_and_a_function_of_the_completion_step():
    from core.evaluation.evaluate import completion_only_score

    sc, partial, only = _rollouts({})
    for name in ("stay", "random"):
        r, o = partial[name], only[name]
        np.testing.assert_array_equal(r.completion_step, o.completion_step)  # same trials, same draws
        assert (r.score > o.score).any()  # partial credit is counted in one and not the other
        np.testing.assert_allclose(r.completion_score, o.score, atol=1e-12)
        np.testing.assert_allclose(o.completion_score, o.score, atol=1e-12)
        # no sudden event: the all-zero state is absorbing, so the completion step determines it
        np.testing.assert_allclose(completion_only_score(r.completion_step, sc.horizon, sc.discount),
                                   r.completion_score, atol=1e-12)
        s = r.summary()
        assert s["completion_score"] == pytest.approx(r.completion_score.mean())
        assert s["completion_score_ci95"][0] < s["completion_score"] < s["completion_score_ci95"][1]
    # a known case: complete after step 3 of 5 with gamma 0.5 earns 0.5^2 + 0.5^3 + 0.5^4
    assert completion_only_score(np.array([3, -1, 1]), 5, 0.5) == pytest.approx([0.4375, 0.0, 1.9375])


def test_under_a_sudden_event_the_completion_only_score_is_summed_not_derived():
    from core.evaluation.evaluate import completion_only_score

    sc, partial, only = _rollouts({"sudden_event": 10, "deadline": 30})
    r, o = partial["stay"], only["stay"]
    np.testing.assert_allclose(r.completion_score, o.score, atol=1e-12)
    # completions before the event earn reward the completion step (counted from the event on) does not see
    derived = completion_only_score(r.completion_step, sc.horizon, sc.discount)
    assert (r.completion_score > derived + 1e-9).any() and (r.completion_score >= derived - 1e-12).all()
