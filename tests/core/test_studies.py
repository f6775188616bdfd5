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
        assert {"id", "statement", "metric", "values", "agrees", "note"} <= set(c)


def test_plan_sizes_and_protocols():
    q, f = studies.plan("fig4a", quick=True), studies.plan("fig4a", quick=False)
    assert f.trials == 2000 and studies.plan("fig5a", quick=False).trials == 1000
    assert q.episodes < f.episodes and q.seeds <= f.seeds
    assert studies.plan("fig6", quick=False).groups[0].eval.heavy
    ev = studies.plan("fig8", quick=False).groups[0].eval
    assert (ev.sudden_event, ev.deadline) == (10, 30)
    assert studies.plan("fig5a", quick=False).spec.scenario.auxiliary == 2
    assert {c.reward for c in studies.plan("fig6").groups[0].configs} == {"belief", "system"}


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
    yes = studies.summarize("fig4a", p, fake_results(p, {"nh0": 1.0, "nh1": 2.0, "nh2": 1.5, "nh3": 1.0}))
    no = studies.summarize("fig4a", p, fake_results(p, {"nh0": 3.0, "nh1": 2.0, "nh2": 1.5, "nh3": 1.0}))
    assert yes["claims"][0]["agrees"] and not no["claims"][0]["agrees"]
    assert yes["studies"]["fig4a"]["variants"][0]["ci_basis"] == "seeds"
    p5 = studies.plan("fig5a", quick=True)
    inner = studies.summarize("fig5a", p5, fake_results(p5, {f"noisy{m}": [1, 2, 3, 2, 1][m] for m in range(5)}))
    edge = studies.summarize("fig5a", p5, fake_results(p5, {f"noisy{m}": 5 - m for m in range(5)}))
    assert inner["claims"][0]["agrees"] and not edge["claims"][0]["agrees"]
