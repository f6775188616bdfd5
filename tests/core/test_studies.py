"""Every study of Sec. III runs end to end at a tiny size and yields its claims."""

import numpy as np
import pytest

from core import studies
from core.evaluation import TrialResults

CLAIMS = {"fig4a": "C1", "fig4b": "C2", "fig5a": "C3", "fig5b": "C4", "fig6": "C5", "fig7": None, "fig8": "C6"}


@pytest.mark.parametrize("name", list(studies.STUDIES))
def test_tiny_study_end_to_end(name):
    out = studies.run_study(name, quick=True, episodes=8, seeds=1, trials=16)
    study = out["studies"][name]
    assert [v["label"] for v in study["variants"]] == [v.label for v in studies.STUDIES[name].variants]
    for v in study["variants"]:
        assert v["trials"] == 16 and v["seeds"] == 1
        assert sum(v["histogram"]["counts"]) == 16
        assert len(v["curve"]["system_score"]["mean"]) == 8
        assert v["ci95"][0] <= v["mean"] <= v["ci95"][1]
        assert set(v["baselines"]) == {"stay", "random", "optimum"}
        # the potential beside every variant; no learned team or baseline beats it beyond noise
        assert v["potential"]["method"] in ("exact", "heuristic")
        opt = v["baselines"]["optimum"]
        if v["potential"]["method"] == "exact":
            assert max(v["mean"], v["baselines"]["stay"]["mean"]) <= opt["ci95"][1] + 1e-9
    ids = [c["id"] for c in out["claims"]]
    assert ids == ([CLAIMS[name]] if CLAIMS[name] else [])
    for c in out["claims"]:
        assert {"id", "statement", "metric", "values", "agrees", "verdict", "note"} <= set(c)
        assert c["verdict"] in studies.VERDICTS


def test_plan_sizes_and_protocols():
    q, f = studies.plan("fig4a", quick=True), studies.plan("fig4a", quick=False)
    assert f.trials == 2000 and studies.plan("fig5a", quick=False).trials == 1000
    assert q.episodes < f.episodes and q.seeds <= f.seeds
    assert studies.plan("fig6", quick=False).groups[0].eval.heavy
    ev = studies.plan("fig8", quick=False).groups[0].eval
    assert (ev.sudden_event, ev.deadline) == (10, 30)
    assert studies.plan("fig5a", quick=False).spec.scenario.auxiliary == 2
    assert {c.reward for g in studies.plan("fig6").groups for c in g.configs} == {"belief", "completion"}


def fake_results(p, means):
    out = {}
    for g in p.groups:
        for label, v, s in zip(g.labels, g.variants, g.seeds, strict=True):
            rng = np.random.default_rng(s)
            score = rng.normal(means[v], 0.1, 200)
            out[label] = {"curve": [{"episode": i, "system_score": means[v] * i / 50, "belief_reward": 0.0,
                                     "agent_belief_rewards": [0.0], "epsilon": 0.1} for i in range(50)],
                          "trials": TrialResults(score, np.full(200, 5), np.zeros(200, bool))}
    return out


def test_claim_logic_agrees_and_disagrees():
    p = studies.plan("fig4a", quick=True, seeds=3)
    yes = studies.summarize("fig4a", p, fake_results(p, {"nh0": 1.0, "nh1": 2.0, "nh2": 1.5}))
    no = studies.summarize("fig4a", p, fake_results(p, {"nh0": 3.0, "nh1": 2.0, "nh2": 1.5}))
    assert yes["claims"][0]["agrees"] and not no["claims"][0]["agrees"]
    assert (yes["claims"][0]["verdict"], no["claims"][0]["verdict"]) == ("agrees", "contradicts")
    assert yes["studies"]["fig4a"]["variants"][0]["ci_basis"] == "seeds"
    p5 = studies.plan("fig5a", quick=True)
    inner = studies.summarize("fig5a", p5, fake_results(p5, {f"noisy{m}": [1, 2, 3, 2, 1][m] for m in range(5)}))
    edge = studies.summarize("fig5a", p5, fake_results(p5, {f"noisy{m}": 5 - m for m in range(5)}))
    assert inner["claims"][0]["agrees"] and not edge["claims"][0]["agrees"]


def _st(mean, lo, hi, fr=0.0, flo=0.0, fhi=0.0, std=1.0):
    return {"mean": mean, "ci95": [lo, hi], "failure_rate": fr, "failure_ci95": [flo, fhi], "std": std,
            "std_ci95": None, "ci_basis": "seeds"}


def test_three_valued_verdicts_on_known_intervals():
    clear = {"a": _st(1, 0.9, 1.1), "b": _st(2, 1.9, 2.1), "c": _st(0, -0.1, 0.1)}
    overlap = {"a": _st(1, 0.5, 1.5), "b": _st(1.2, 0.8, 1.6), "c": _st(0, -0.1, 0.1)}
    check = studies.best_is("b")
    assert check(clear, {})[1:3] == (True, "agrees")
    assert check(overlap, {})[1:3] == (True, "inconclusive")
    assert studies.best_is("a")(clear, {})[1:3] == (False, "contradicts")  # b clearly above a
    assert studies.best_is("a")(overlap, {})[1:3] == (False, "inconclusive")
    # the deciding comparison is target vs its strongest rival, not vs every variant
    assert studies.best_is("c")(overlap, {})[1:3] == (False, "contradicts")
    # interior: best interior (b) vs best end (a or c)
    assert studies.interior_best(clear, {})[1:3] == (True, "agrees")
    ends_win = {"a": _st(3, 2.9, 3.1), "b": _st(2, 1.9, 2.1), "c": _st(0, -0.1, 0.1)}
    assert studies.interior_best(ends_win, {})[1:3] == (False, "contradicts")
    # failure: lower is better, decided on the failure intervals
    fail = {"a": _st(0, 0, 0, 0.5, 0.4, 0.6), "b": _st(0, 0, 0, 0.2, 0.1, 0.3), "c": _st(0, 0, 0, 0.25, 0.15, 0.35)}
    assert studies.lowest_failure("b")(fail, {})[1:3] == (True, "inconclusive")
    assert studies.lowest_failure("a")(fail, {})[1:3] == (False, "contradicts")
    assert studies.all_of(["agrees", "agrees"]) == "agrees"
    assert studies.all_of(["agrees", "inconclusive"]) == "inconclusive"
    assert studies.all_of(["inconclusive", "contradicts", "agrees"]) == "contradicts"
    assert not studies.separated(None, [0, 1]) and not studies.separated([0, float("nan")], [2, 3])


def _curve(values):
    return [{"episode": i, "belief_reward": float(v), "system_score": 0.0} for i, v in enumerate(values)]


def test_onset_on_belief_reward_with_threshold_above_the_random_level():
    # every team gets 0.2 while exploring (first 20 episodes), 0.3 after, and steps up to 1.0 at a known episode
    def step_at(e, n=200):
        i = np.arange(n)
        return _curve(np.where(i < 20, 0.2, np.where(i < e, 0.3, 1.0)))

    curves = {"early": [step_at(40), step_at(50), step_at(60)], "late": [step_at(120), step_at(130), step_at(140)]}
    thr, rand, best = studies.onset_threshold(curves)
    assert rand == pytest.approx(0.2) and best == pytest.approx(1.0) and thr == pytest.approx(0.6)
    on = studies.onsets(curves, thr)
    # threshold 0.2 + (1.0 - 0.2) / 2 = 0.6; the rolling mean 0.3 + 0.035 k passes it at k = 9 ones: e + 8
    assert on["early"]["per_seed"] == [48, 58, 68] and on["late"]["per_seed"] == [128, 138, 148]
    assert on["early"]["mean"] == pytest.approx(58) and on["early"]["ci95"][0] < 58 < on["early"]["ci95"][1]
    assert studies.later_onset(on, ("late",), ("early",)) == (True, "agrees")
    assert studies.later_onset(on, ("early",), ("late",)) == (False, "contradicts")
    # a team that never reaches the threshold is censored at the curve's length
    flat = studies.onsets({"flat": [_curve(np.full(200, 0.2))] * 3}, thr)["flat"]
    assert flat["per_seed"] == [200, 200, 200]
    # overlapping seeds: no verdict either way; fewer than 3 seeds: no interval, so no verdict
    mixed = {"a": [step_at(40), step_at(130), step_at(60)], "b": [step_at(120), step_at(50), step_at(140)]}
    assert studies.later_onset(studies.onsets(mixed, thr), ("b",), ("a",))[1] == "inconclusive"
    two = studies.onsets({k: v[:2] for k, v in curves.items()}, thr)
    assert two["late"]["ci95"] is None and studies.later_onset(two, ("late",), ("early",)) == (True, "inconclusive")


def test_std_is_per_seed_then_averaged_not_pooled():
    # two seeds, each with trial std exactly 1, far apart: pooling would count the seed gap as trial noise
    base = np.array([-1.0, 1.0] * 50) * np.sqrt(99 / 100)  # sample std (ddof=1) = 1
    trials = [TrialResults(m + base, np.full(100, 3), np.zeros(100, bool)) for m in (0.0, 10.0, 20.0)]
    st = studies.variant_stats(trials)
    assert st["std_per_seed"] == pytest.approx([1.0, 1.0, 1.0])
    assert st["std"] == pytest.approx(1.0) and st["std_pooled"] > 8
    assert st["std_ci95"] == pytest.approx([1.0, 1.0])


def test_fig4a_trains_nh0_and_nh3_once():
    p = studies.plan("fig4a", quick=True, seeds=3)
    assert set(p.by_variant()) == {"nh0", "nh1", "nh2"}
    assert studies.STUDIES["fig4a"].variants[3].team.agents == studies.STUDIES["fig4a"].variants[0].team.agents
    out = studies.summarize("fig4a", p, fake_results(p, {"nh0": 1.0, "nh1": 2.0, "nh2": 1.5}))
    v = {x["label"]: x for x in out["studies"]["fig4a"]["variants"]}
    assert list(v) == ["nh0", "nh1", "nh2", "nh3"] and v["nh3"]["same_as"] == "nh0" and v["nh3"]["x"] == 3
    assert v["nh3"]["mean"] == v["nh0"]["mean"] and "same team" in v["nh3"]["note"]
    assert set(out["claims"][0]["values"]) == {"nh0", "nh1", "nh2"}  # the duplicate is not a rival
    assert out["claims"][0]["verdict"] == "agrees"
    assert studies.plan("fig4b", quick=True).by_variant().keys() == {"nh0", "nh1", "nh2", "nh3"}


def test_fig6_full_trains_on_completion_and_fig78_have_u0():
    full = [c for g in studies.plan("fig6").groups for c in g.configs if c.preset == "fig6:full"]
    assert full and {c.reward for c in full} == {"completion"}
    for name in ("fig7", "fig8"):
        us = [v.team.agents[0].u for v in studies.STUDIES[name].variants]
        assert us[0] == 0.0 and us == sorted(us)


def test_completion_reward_is_the_system_reward_with_system_w_0():
    # two stacked runs on the same episodes and random actions: one on the system reward, one on "completion"
    from core.learner import LearnerParams, TrainConfig, Trainer
    from core.presets import DISASTER_RELIEF, uniform_team

    lp = LearnerParams(eps_start=1.0, eps_end=1.0, num_envs=64, learning_starts=10**6)
    cfgs = [TrainConfig(DISASTER_RELIEF, uniform_team(3), episodes=64, seed=0, reward=r, learner=lp).validate()
            for r in ("system", "completion")]
    tr = Trainer(cfgs)
    tr.run_round()
    n = tr.n
    sys_r, comp_r = tr.buf_rew[:n, :tr.buf_size].numpy(), tr.buf_rew[n:2 * n, :tr.buf_size].numpy()
    assert ((sys_r > 0) & (sys_r < 1)).any() and (sys_r >= 1).any()  # both partial credit and completions occur
    np.testing.assert_array_equal(comp_r, (sys_r >= 1).astype(np.float32))
