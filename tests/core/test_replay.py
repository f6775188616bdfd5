"""The replay of trial N is that very trial of the batched evaluation, step by step."""

import numpy as np
import pytest

from core.evaluation.evaluate import EvalConfig, evaluate_baselines
from core.evaluation.replay import replay, setup
from core.model import env
from core.model.render import ansi_frame
from core.spec.presets import get_preset
from core.spec.specs import SpecError

CFG = EvalConfig(trials=12)


@pytest.mark.parametrize("policy", ["random", "stay", "worst"])
def test_replay_equals_the_batched_trial(policy):
    p = get_preset("fig4-nh1")
    batched = evaluate_baselines(p.scenario, p.team, CFG)[policy]
    for trial in (0, 7, 11):
        r = replay(setup(p.scenario, p.team, CFG, trial, policy))
        assert r["score"] == pytest.approx(batched.score[trial], abs=1e-12)
        comp = batched.completion_step[trial]
        assert r["completion_step"] == (int(comp) if comp >= 0 else None)
        assert r["failed"] == bool(batched.failed[trial])


def test_same_trial_same_initial_state_under_every_policy():
    p = get_preset("fig4-nh0")
    first = [replay(setup(p.scenario, p.team, CFG, 3, pol))["steps"][0]["levels"] for pol in ("random", "stay")]
    assert first[0] == first[1]


def test_steps_shape_and_beliefs_are_distributions():
    p = get_preset("disaster-relief")
    r = replay(setup(p.scenario, p.team, CFG, 2, "stay"))
    sc = p.scenario
    assert len(r["steps"]) == sc.horizon + 1
    for s in r["steps"][1:]:
        b = np.array(s["beliefs"])
        assert b.shape == (p.team.n, sc.houses, sc.demands, sc.levels)
        assert np.allclose(b.sum(-1), 1.0, atol=1e-3) and (b >= 0).all()
        assert s["positions"] == [0, 1, 2]
        for i, msgs in enumerate(s["messages"]):
            assert {m["from"] for m in msgs} == set(range(p.team.n)) - {i}
            for m in msgs:
                assert m["outcome"] in ("intact", "corrupted", "lost")
                assert (m["observation"] is None) == (m["outcome"] == "lost")
                if m["outcome"] == "intact":  # an intact report says what its sender observed
                    assert m["observation"] == s["observations"][m["from"]]


def test_messages_are_the_ones_the_belief_used():
    """The recorded heard/lost pattern is the env's own `heard` of that step (what the belief update used)."""
    p = get_preset("fig4-nh2")
    st = setup(p.scenario, p.team, CFG, 5, "random")
    r = replay(st)
    state = env.reset(st.keys, st.params)
    for t in range(p.scenario.horizon):
        actions = st.policy(state, t)
        state, info = env.step(state, actions, st.params)
        rec = r["steps"][t + 1]
        assert rec["positions"] == actions[0].tolist()
        for i, msgs in enumerate(rec["messages"]):
            for m in msgs:
                assert (m["outcome"] != "lost") == bool(info.heard[0, i, m["from"]])
    outcomes = {m["outcome"] for s in r["steps"][1:] for msgs in s["messages"] for m in msgs}
    assert outcomes == {"intact", "corrupted", "lost"}  # comm 2 over 30 steps: every outcome occurs


def test_bad_trial_and_policy_name_the_field():
    p = get_preset("fig4-nh0")
    with pytest.raises(SpecError, match="^trial: must be an integer in 0..11"):
        setup(p.scenario, p.team, CFG, 12, "stay")
    with pytest.raises(SpecError, match="^policy: must be one of"):
        setup(p.scenario, p.team, CFG, 0, "best")
    with pytest.raises(SpecError, match="^policy: 'team' needs"):
        setup(p.scenario, p.team, CFG, 0, "team")


def test_ansi_frame_lists_every_house_and_agent():
    p = get_preset("fig4-nh0")
    r = replay(setup(p.scenario, p.team, CFG, 1, "stay"))
    text = ansi_frame(r["steps"][4], 3, 2, 3)
    assert text.splitlines()[0].startswith("t=4")
    assert "house 2: fire=" in text and "agents: 2" in text


def test_team_policy_with_a_network_that_reads_more_than_its_belief():
    """A learner reading heard headers and the clock is evaluated and replayed on the whole EnvState."""
    from core.evaluation.evaluate import evaluate_nets
    from core.learning.config import LearnerParams, TrainConfig
    from core.learning.learner import make_trainer

    p = get_preset("fig4-nh0")
    lp = LearnerParams(hidden=(8,), learning_starts=16, batch_size=8, buffer_size=256, num_envs=2,
                       inputs=("heard", "clock"), horizon="finite")
    cfg = TrainConfig(scenario=p.scenario, team=p.team, learner=lp, episodes=4, seed=1).validate()
    trainer = make_trainer([cfg])
    while trainer.episodes_done < cfg.episodes:
        trainer.run_round()
    batched = evaluate_nets(trainer.online, [p.team], p.scenario, CFG)[0]
    for trial in (0, 5):
        r = replay(setup(p.scenario, p.team, CFG, trial, "team", trainer.online))
        assert r["score"] == pytest.approx(batched.score[trial], abs=1e-12)
