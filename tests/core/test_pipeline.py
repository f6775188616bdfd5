"""core.experiments.pipeline: plans of arbitrary configs, the hooks (progress, checkpoints, stops), pieces that give the
numbers of the whole, and summaries with the baselines beside every variant."""

from __future__ import annotations

import contextlib
from dataclasses import replace

import numpy as np
import pytest

from core.evaluation.evaluate import EvalConfig, TrialResults
from core.experiments import pipeline
from core.learning.config import LearnerParams, TrainConfig
from core.learning.learner import make_trainer
from core.spec.presets import DISASTER_RELIEF, get_preset
from core.studies import catalog as studies

LP = LearnerParams(hidden=(16,), learning_starts=64, batch_size=16, buffer_size=2000)
EV = EvalConfig(trials=12, baselines=("random", "stay"))
pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


def cfg(preset="fig4-nh1", seed=0, episodes=16, horizon=10, **kw) -> TrainConfig:
    p = get_preset(preset)
    return TrainConfig(replace(p.scenario, horizon=horizon), p.team, episodes=episodes, seed=seed,
                       learner=kw.pop("learner", LP), preset=preset, **kw).validate()


def same_results(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for label, r in a.items():
        assert r["curve"] == b[label]["curve"], label
        for f in ("score", "completion_step", "failed"):
            assert np.array_equal(getattr(r["trials"], f), getattr(b[label]["trials"], f)), (label, f)
        assert set(r.get("baselines", {})) == set(b[label].get("baselines", {})), label
        for name, t in r.get("baselines", {}).items():
            assert np.array_equal(t.score, b[label]["baselines"][name].score), (label, name)


def test_a_plan_of_configs_groups_what_can_share_a_trainer_and_keeps_the_given_order():
    configs = [cfg(seed=0), cfg(episodes=8), cfg(seed=1), cfg("fig4-nh2", seed=3), cfg(episodes=8, seed=5)]
    p = pipeline.make_plan("mix", configs, EV, labels=["a0", "s0", "a1", "b3", "s5"],
                           variants=["a", "s", "a", "b", "s"], baselines_once=True)
    assert [g.labels for g in p.groups] == [["a0", "a1", "b3"], ["s0", "s5"]]  # by episodes (rounds)
    assert [it.label for it in p.items] == ["a0", "s0", "a1", "b3", "s5"]
    assert p.by_variant() == {"a": ["a0", "a1"], "s": ["s0", "s5"], "b": ["b3"]}
    # the baselines once per variant: beside its lowest seed
    marked = {lab for g in p.groups for lab, w in zip(g.labels, g.with_baselines, strict=True) if w}
    assert marked == {"a0", "b3", "s0"}
    assert p.total_episodes == 16 * 3 + 8 * 2
    every = pipeline.make_plan("mix", configs, EV)
    assert all(all(g.with_baselines) for g in every.groups) and [it.label for it in every.items] == [
        "c0", "c1", "c2", "c3", "c4"]
    with pytest.raises(ValueError, match="unique"):
        pipeline.make_plan("x", configs[:2], EV, labels=["a", "a"])


def test_grid_is_teams_by_scenarios_by_seeds():
    teams = {k: get_preset(k).team for k in ("fig4-nh0", "fig4-nh1")}
    short = replace(DISASTER_RELIEF, horizon=10, name="short").validate()
    p = pipeline.grid(teams, {"dr": DISASTER_RELIEF, "short": short}, range(2), episodes=8, eval=EV, learner=LP)
    assert [it.label for it in p.items] == [f"{t}@{s}/s{k}" for s in ("dr", "short") for t in teams for k in (0, 1)]
    assert len(p.groups) == 2  # one Trainer per scenario
    assert {it.config.scenario.horizon for it in p.items if it.variant.endswith("@short")} == {10}
    one = pipeline.grid(teams, {"dr": DISASTER_RELIEF}, [4], episodes=8, eval=None, learner=LP)
    assert [it.label for it in one.items] == ["fig4-nh0/s4", "fig4-nh1/s4"] and one.groups[0].eval is None


def test_pieces_of_a_plan_give_the_numbers_of_the_whole():
    """What lets an executor put the pieces anywhere: runs are the same stacked or in pieces."""
    p = studies.plan("fig4a", True, episodes=8, seeds=2, trials=12, learner=LP)
    whole = pipeline.run(p)
    for n in (1, 3, 4, 5):
        parts = pipeline.split(p, n)
        # fig4a trains n_h = 0, 1, 2 (n_h = 3 is n_h = 0's team, shown as a copy): 3 variants x 2 seeds, cut
        # into near-equal stacks (pipeline.stacks: 4 and 5 give two of 3, not 4 + 2 or 5 + 1)
        assert [len(g) for g in parts] == ([1] * 6 if n == 1 else [3, 3])
        got: dict = {}
        for g in parts:
            got.update(pipeline.run_group(g, baselines=p.baselines))
        same_results({lab: got[lab] for lab in whole}, whole)
    assert {lab for lab, r in whole.items() if "baselines" in r} == {f"nh{k}/s0" for k in range(3)}
    assert set(whole["nh0/s0"]["baselines"]) == set(studies.BASELINES_SHOWN)


class Stop(pipeline.Stopped):
    pass


class Keep(pipeline.Stopped):
    keep = True


def test_train_hooks_progress_checkpoints_and_stops():
    c = cfg(episodes=40)  # 5 rounds of 8
    seen, saved = [], []
    hooks = pipeline.Hooks(on_round=lambda tr, rows: seen.append((tr.episodes_done, len(rows[0]))),
                           checkpoint=lambda tr: saved.append(tr.episodes_done), checkpoint_every=16)
    pipeline.train(make_trainer([c]), hooks)
    assert seen == [(8, 8), (16, 8), (24, 8), (32, 8), (40, 8)]
    assert saved == [16, 32, 40]  # every 16 episodes, and the end
    for exc, expect in ((Stop, [16]), (Keep, [16, 24])):
        saved.clear()
        rounds = []

        def check(exc=exc, rounds=rounds):
            if len(rounds) == 3:
                raise exc
            rounds.append(1)

        with pytest.raises(exc):
            pipeline.train(make_trainer([c]), replace(hooks, check_stop=check))
        assert saved == expect  # a keeping stop checkpoints the rounds since the last checkpoint
    # resumed from a checkpoint at 16: nothing saved again unless trained further
    saved.clear()
    done = make_trainer([c])
    pipeline.train(done)
    pipeline.train(done, hooks, saved_at=40)
    assert saved == []


def test_a_resumed_trainer_continues_exactly():
    c = cfg(episodes=32, seed=4)
    ref = pipeline.train(make_trainer([c]))
    states = []

    def shutdown(tr, rows):
        raise Keep  # e.g. a worker told to stop while it reports a round

    with pytest.raises(Keep):
        pipeline.train(make_trainer([c]), pipeline.Hooks(checkpoint=lambda tr: states.append(tr.run_state(0)),
                                                    on_round=shutdown))
    assert len(states) == 1 and states[0]["counters"]["rounds_done"] == 1
    again = make_trainer([c])
    again.load_run_state(0, states[0])
    pipeline.train(again, saved_at=8)
    assert again.curves[0] == ref.curves[0]
    for a, b in zip(again.online.parameters(), ref.online.parameters(), strict=True):
        assert np.array_equal(a.detach().numpy(), b.detach().numpy())

    def from_checkpoint(configs):
        t = make_trainer(configs)
        t.load_run_state(0, states[0])
        return t

    group = pipeline.make_plan("one", [c], EV).groups[0]  # the resume hook, through run_group
    same_results(pipeline.run_group(group, pipeline.Hooks(resume=from_checkpoint)), pipeline.run_group(group))
    assert pipeline.start([c], pipeline.Hooks(resume=lambda cs: None))[1] is None  # nothing to resume: fresh


def test_evaluate_runs_the_baselines_where_asked_and_reports_each_run():
    cs = [cfg(seed=s, episodes=8) for s in range(3)]
    tr = pipeline.train(make_trainer(cs))
    guarded, heard = [], []

    @contextlib.contextmanager
    def guard():
        guarded.append(1)
        yield

    out = pipeline.evaluate(tr.online, cs, EV, with_baselines=[True, False, True], todo=[1, 2],
                            hooks=pipeline.Hooks(guard=guard, on_evaluated=lambda k, r: heard.append(k)))
    assert list(out) == [1, 2] and heard == [1, 2]
    assert "baselines" not in out[1] and set(out[2]["baselines"]) == {"random", "stay"}
    assert out[2]["report"]["team"]["mean"] == pytest.approx(float(out[2]["trials"].score.mean()))
    assert len(guarded) == 2  # the teams' batched call, and run 2's baselines
    alone = pipeline.evaluate(tr.online, cs, replace(EV, baselines=("worst",)), baselines=("stay",))
    assert all(set(r["baselines"]) == {"stay"} for r in alone.values())  # `baselines` names win
    assert np.array_equal(alone[2]["trials"].score, out[2]["trials"].score)
    assert np.array_equal(alone[2]["baselines"]["stay"].score, out[2]["baselines"]["stay"].score)


def fake(score: float, n: int = 50) -> TrialResults:
    return TrialResults(np.full(n, score), np.full(n, 4), np.zeros(n, bool))


def test_the_generic_summary_shows_baselines_and_potential_beside_every_variant():
    p = pipeline.make_plan("mine", [cfg(seed=0), cfg(seed=1), cfg("fig4-nh2")], EV,
                           labels=["a/s0", "a/s1", "b"], variants=["a", "a", "b"])
    curve = [{"episode": i, "system_score": 1.0, "belief_reward": 0.0, "agent_belief_rewards": [0.0],
              "epsilon": 0.1} for i in range(30)]
    pot = {"value": 9.0, "method": "exact", "seconds": 1.5, "cached": False}
    results = {
        "a/s0": {"curve": curve, "trials": fake(5.0),
                 "baselines": {"random": fake(2.0), "optimum": fake(8.0)},
                 "report": {"potential": pot, "baselines": {"random": {"potential_fraction": 0.0}}}},
        "a/s1": {"curve": curve, "trials": fake(7.0), "baselines": {"random": fake(-1.0)}},
        "b": {"curve": curve, "trials": fake(3.0)},
    }
    out = pipeline.summarize(p, results)
    rows = {v["label"]: v for v in out["studies"]["mine"]["variants"]}
    assert rows["a"]["mean"] == 6.0 and rows["a"]["seeds"] == 2 and rows["a"]["trials"] == 100
    assert rows["a"]["baselines"]["random"]["mean"] == 2.0  # the first run that has them
    assert rows["a"]["baselines"]["random"]["potential_fraction"] == 0.0
    assert rows["a"]["potential"] == {"value": 9.0, "method": "exact"}  # no timing
    assert rows["a"]["potential_fraction"] == pytest.approx((6.0 - 2.0) / (8.0 - 2.0))
    assert rows["b"]["baselines"] == {} and "potential" not in rows["b"]
    assert out["claims"] == []


def test_claims_are_the_data_declared_on_each_study():
    assert [c.id for s in studies.STUDIES.values() for c in s.claims] == ["C1", "C2", "C3", "C4", "C5", "C6"]
    p = studies.plan("fig4a", True, seeds=3)
    stats = {v.label: {"mean": m, "ci95": [m - 0.1, m + 0.1], "ci_basis": "seeds"}
             for v, m in zip(p.spec.variants, (1.0, 2.0, 1.5, 1.0), strict=True)}
    c1 = p.spec.claims[0].evaluate(stats, {})
    assert c1["agrees"] and c1["verdict"] == "agrees" and c1["values"]["nh1"]["mean"] == 2.0
    assert c1["note"].startswith("best of nh1 vs the rest: nh1 ahead of nh2, clearly")
    mine = studies.Claim("X1", "nh0 is best", "mean", studies.best_is("nh0"))
    spec = replace(p.spec, claims=(mine,))
    res = {lab: {"curve": [{"episode": 0, "system_score": 0.0, "belief_reward": 0.0, "agent_belief_rewards": [0.0],
                            "epsilon": 1.0}], "trials": fake(float(lab[2]) + 0.01 * float(lab[-1]))}
           for lab in (it.label for it in p.items)}
    out = studies.summarize("fig4a", replace(p, spec=spec), res)
    assert [c["id"] for c in out["claims"]] == ["X1"] and not out["claims"][0]["agrees"]
