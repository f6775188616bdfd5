"""Every study of Sec. III runs end to end at a tiny size and yields its claims."""

import numpy as np
import pytest

from core.evaluation.evaluate import TrialResults
from core.studies import catalog as studies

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
        assert set(v["baselines"]) == {"stay", "random", "optimum", "planner"}
        # the potential beside every variant; no learned team or baseline beats it beyond noise
        assert v["potential"]["method"] in ("exact", "heuristic")
        opt = v["baselines"]["optimum"]
        if v["potential"]["method"] == "exact":
            assert max(v["mean"], v["baselines"]["stay"]["mean"]) <= opt["ci95"][1] + 1e-9
        # the completion-only score beside the partial-credit one: never above it (partial credit only adds)
        for x in (v, *v["baselines"].values()):
            assert 0.0 <= x["completion_score"] <= x["mean"] + 1e-9
    ref = study["reference"]
    assert set(ref["train"]) >= {"policy", "completion_rate", "score"} and set(ref["eval"]) >= set(ref["train"])
    assert ref["variant"] in [v.label for v in studies.STUDIES[name].variants]
    # its evaluation view is the optimum baseline beside that variant, on the same trials
    opt = next(v for v in study["variants"] if v["label"] == ref["variant"])["baselines"]["optimum"]
    assert ref["eval"]["score"] == pytest.approx(opt["mean"], abs=1e-12)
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


def test_every_verdict_says_whether_it_holds_with_any_one_seed_left_out():
    p = studies.plan("fig4a", quick=True, seeds=4)
    clear = studies.summarize("fig4a", p, fake_results(p, {"nh0": 1.0, "nh1": 2.0, "nh2": 1.5}))["claims"][0]
    assert clear["verdict"] == "agrees" and clear["stable"] is True
    assert clear["without_seed"] == {s: "agrees" for s in ("0", "1", "2", "3")}
    # nh1 ahead on three seeds and far behind on seed 3: the verdict moves when seed 3 goes
    res = fake_results(p, {"nh0": 1.0, "nh1": 2.0, "nh2": 1.5})
    for lab in ("nh1/s3",):
        r = res[lab]["trials"]
        res[lab]["trials"] = TrialResults(r.score - 6.0, r.completion_step, r.failed)
    edge = studies.summarize("fig4a", p, res)["claims"][0]
    assert edge["stable"] is False and edge["without_seed"]["3"] == "agrees" != edge["verdict"]
    two = studies.summarize("fig4a", studies.plan("fig4a", quick=True, seeds=2),
                            fake_results(studies.plan("fig4a", quick=True, seeds=2), {"nh0": 1, "nh1": 2, "nh2": 1}))
    assert two["claims"][0]["stable"] is None and two["claims"][0]["without_seed"] == {}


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
    from core.learning.config import LearnerParams, TrainConfig
    from core.learning.learner import make_trainer
    from core.spec.presets import DISASTER_RELIEF, uniform_team

    lp = LearnerParams(eps_start=1.0, eps_end=1.0, num_envs=64, learning_starts=10**6)
    cfgs = [TrainConfig(DISASTER_RELIEF, uniform_team(3), episodes=64, seed=0, reward=r, learner=lp).validate()
            for r in ("system", "completion")]
    tr = make_trainer(cfgs)
    tr.run_round()
    n = tr.n
    sys_r, comp_r = tr.memory.rew[:n, :tr.memory.size].numpy(), tr.memory.rew[n:2 * n, :tr.memory.size].numpy()
    assert ((sys_r > 0) & (sys_r < 1)).any() and (sys_r >= 1).any()  # both partial credit and completions occur
    np.testing.assert_array_equal(comp_r, (sys_r >= 1).astype(np.float32))


@pytest.mark.parametrize("quick", [True, False])
@pytest.mark.parametrize("name", list(studies.STUDIES))
def test_every_study_uses_a_scenario_its_reference_completes(name, quick):
    """Issue 13: a centralised full-information policy completes >= 80% of trials by the deadline, in the
    training view and in the evaluation view, at the study's own trial counts."""
    from core.studies.reference import REFERENCE_MIN, study_reference

    p = studies.plan(name, quick)
    ref = study_reference(p.scenario, {v.label: v.team for v in p.spec.variants}, p.groups[0].eval)
    assert ref["train"]["trials"] == ref["eval"]["trials"] == p.trials
    for view in ("train", "eval"):
        assert ref[view]["completion_rate"] >= REFERENCE_MIN, (name, view, ref[view])
    assert ref["meets"]


def test_the_study_reference_is_the_team_it_completes_least_often(monkeypatch):
    from core.spec.presets import fig4_team
    from core.studies import reference as sr

    rates = {1: (0.95, 0.9), 2: (0.99, 0.7)}  # by the team's first fire capability (nh1: 1, nh0: 2)
    seen = []

    def fake(scenario, team, ec):
        seen.append(team.agents[0].fire)
        tr, ev = rates[team.agents[0].fire]
        return {v: {"policy": "optimum", "completion_rate": r, "score": 0.0} for v, r in (("train", tr), ("eval", ev))}

    monkeypatch.setattr(sr, "reference", fake)
    teams = {"nh0": fig4_team(0), "nh1": fig4_team(1), "nh3": fig4_team(3)}
    ref = sr.study_reference(studies.DISASTER_RELIEF, teams, studies.EvalConfig(trials=10))
    assert seen == [2, 1]  # nh3 has nh0's capabilities: checked once
    assert ref["variant"] == "nh0" and ref["eval"]["completion_rate"] == 0.7 and not ref["meets"]
    assert ref["teams"] == {"nh0": {"train": 0.99, "eval": 0.7}, "nh1": {"train": 0.95, "eval": 0.9}}
    assert sr.meets({"train": {"completion_rate": 0.8}, "eval": {"completion_rate": 0.8}})
    assert not sr.meets({"train": {"completion_rate": 0.79}, "eval": {"completion_rate": 1.0}})


def test_fig5_runs_on_the_calibrated_horizon_and_the_paper_s_is_a_variant():
    from core.spec.presets import DISASTER_RELIEF_AUX
    from core.studies import variants as study_variants

    for name in ("fig5a", "fig5b"):
        assert studies.plan(name).scenario.horizon == 90
        old = studies.plan(name, variant="fig5-h30")
        assert old.scenario == DISASTER_RELIEF_AUX
        assert {c.scenario.horizon for g in old.groups for c in g.configs} == {30}
    assert study_variants.scenario_for("fig5-h30", "fig4a", studies.DISASTER_RELIEF) is studies.DISASTER_RELIEF
    from core.spec.specs import SpecError

    with pytest.raises(SpecError, match="variants"):
        study_variants.parse("default,nonesuch")
    assert study_variants.parse("last_known,default,last_known") == ["default", "last_known"]


def test_robustness_table_has_every_claim_under_every_variant():
    from core.studies import robustness

    p = robustness.plan("fig4a", True, seeds=3, variants="last_known,fig5-h30")
    by = p.by_variant()
    # fig5-h30 changes nothing Fig. 4a uses: its runs are the default's, not trained again
    assert p.runs_of == {"default": "default", "last_known": "last_known", "fig5-h30": "default"}
    assert set(by) == {"nh0", "nh1", "nh2", "last_known:nh0", "last_known:nh1", "last_known:nh2"}
    means = {"nh0": 1.0, "nh1": 2.0, "nh2": 1.5, "last_known:nh0": 3.0, "last_known:nh1": 2.0, "last_known:nh2": 1.5}
    out = p.summary(fake_results(p, means))
    assert out["studies"]["fig4a"]["variant"] == "default" and out["claims"][0]["verdict"] == "agrees"
    rob = out["robustness"]
    assert rob["variants"] == ["default", "last_known", "fig5-h30"] and set(rob["descriptions"]) == set(rob["variants"])
    (c1,) = rob["claims"]
    assert c1["id"] == "C1" and c1["study"] == "fig4a"
    assert c1["verdicts"] == {"default": "agrees", "last_known": "contradicts", "fig5-h30": "agrees"}
    assert c1["estimates"] == {"default": True, "last_known": False, "fig5-h30": True}
    rows = rob["studies"]["fig4a"]
    assert [rows[v]["same_runs_as"] for v in rob["variants"]] == [None, None, "default"]
    for r in rows.values():
        assert set(r["reference"]) == {"train", "eval", "policy", "meets"} and r["horizon"] == 30
    merged = robustness.merge([rob, {**rob, "claims": [{**c1, "id": "C0", "study": "x"}], "studies": {"x": rows}}])
    assert [c["id"] for c in merged["claims"]] == ["C0", "C1"] and set(merged["studies"]) == {"fig4a", "x"}


def test_a_uniform_prior_variant_is_not_rerun_where_no_agent_has_u():
    from core.studies import robustness

    u_only = "u_additive,u_mixture,u_news"
    assert set(robustness.plan("fig4a", True, variants=u_only).runs_of.values()) == {"default"}
    fig8 = robustness.plan("fig8", True, variants=u_only).runs_of  # u > 0 there: each form is its own run
    assert len({fig8["u_mixture"], fig8["u_news"], "default"}) == 3


def test_c5_verdict_on_constructed_stds():
    """C5: high b_th best, above 'full', and the per-seed std falling with b_th (Spearman, p < 0.05)."""
    keys = [f"bth{b:g}" for b in studies.FIG6_BTH]
    falling = {k: _st(1 + i, 0.9 + i, 1.1 + i, std=2.0 - 0.2 * i) for i, k in enumerate(keys)}
    check = studies.high_threshold_best(("bth0.9", "bth0.99"), "full")
    _, ok, v, _ = check({**falling, "full": _st(0, -0.1, 0.1)}, {})
    assert (ok, v) == (True, "agrees")
    flat = {k: {**x, "std": [1.0, 1.2, 0.9, 1.1, 1.05, 0.95][i]} for i, (k, x) in enumerate(falling.items())}
    assert check({**flat, "full": _st(0, -0.1, 0.1)}, {})[2] == "inconclusive"  # Spearman -0.2: no trend
    # 'full' clearly above the high thresholds: contradicts whatever the std does
    assert check({**falling, "full": _st(20, 19.9, 20.1)}, {})[1:3] == (False, "contradicts")


def test_c2_onset_is_inconclusive_when_no_team_learns_above_the_random_level():
    stats = {k: _st(m, m - 0.01, m + 0.01) for k, m in (("nh0", 1.0), ("nh1", 2.0), ("nh2", 1.5), ("nh3", 0.5))}
    flat = {k: [_curve(np.full(100, 0.3))] * 3 for k in stats}
    vals, ok, v, note = studies.best_and_later_onset("nh1", ("nh0", "nh3"), ("nh1", "nh2"))(stats, flat)
    assert v == "inconclusive" and vals["random_level"] == pytest.approx(0.3)
