"""Learner: stacking equals training alone, determinism, resume, and that learning happens."""

import dataclasses

import numpy as np
import pytest
import torch

from core import checkpoint, presets
from core.evaluation import EvalConfig, evaluate_baselines, evaluate_nets
from core.learner import LearnerParams, TrainConfig, Trainer, curve_table, epsilon_at, rolling
from core.specs import SpecError

SMALL = LearnerParams(hidden=(32,), batch_size=32, buffer_size=2000, learning_starts=64, num_envs=4,
                      target_every=50)


def small_config(seed=0, team=None, episodes=16, reward="belief", horizon=8):
    p = presets.get_preset("disaster-relief")
    sc = dataclasses.replace(p.scenario, horizon=horizon).validate()
    return TrainConfig(sc, team or p.team, episodes=episodes, seed=seed, reward=reward, learner=SMALL).validate()


def train(configs):
    tr = Trainer(configs)
    while not tr.finished:
        tr.run_round()
    return tr


def test_stacked_runs_match_runs_trained_alone():
    configs = [small_config(0, presets.fig4_team(1)), small_config(1, presets.fig4_team(2, noisy=True)),
               small_config(2, presets.fig4_team(0), reward="system")]
    stacked = train(configs)
    for k, cfg in enumerate(configs):
        alone = train([cfg])
        assert [r["system_score"] for r in stacked.curves[k]] == [r["system_score"] for r in alone.curves[0]]
        assert [r["agent_belief_rewards"] for r in stacked.curves[k]] == \
            [r["agent_belief_rewards"] for r in alone.curves[0]]
        n = cfg.team.n
        for ps, pa in zip(stacked.online.parameters(), alone.online.parameters(), strict=True):
            torch.testing.assert_close(ps[k * n:(k + 1) * n], pa, rtol=1e-5, atol=1e-6)


def test_same_seed_same_curve_and_evaluation():
    a, b = train([small_config(3)]), train([small_config(3)])
    assert a.curves == b.curves
    ec = EvalConfig(trials=64)
    ra = evaluate_nets(a.online, [a.configs[0].team], a.scenario, ec)[0]
    rb = evaluate_nets(b.online, [b.configs[0].team], b.scenario, ec)[0]
    np.testing.assert_array_equal(ra.score, rb.score)
    np.testing.assert_array_equal(ra.completion_step, rb.completion_step)
    c = train([small_config(4)])
    assert c.curves != a.curves  # a different seed is a different run


def test_resume_from_checkpoint_continues_exactly(tmp_path):
    cfg = small_config(5, episodes=32)
    straight = train([cfg])
    part = Trainer([cfg])
    for _ in range(3):
        part.run_round()
    checkpoint.save(part, 0, tmp_path / "run")
    resumed = checkpoint.resume([tmp_path / "run"])
    assert resumed.episodes_done == 12
    while not resumed.finished:
        resumed.run_round()
    assert resumed.curves[0] == straight.curves[0]
    for pr, ps in zip(resumed.online.parameters(), straight.online.parameters(), strict=True):
        torch.testing.assert_close(pr, ps)


def test_checkpoint_round_trip(tmp_path):
    tr = train([small_config(6)])
    checkpoint.save(tr, 0, tmp_path / "r", {"code_version": "test"})
    cfg, net = checkpoint.load_team(tmp_path / "r")
    assert cfg == tr.configs[0]
    for a, b in zip(net.parameters(), tr.online.parameters(), strict=True):
        torch.testing.assert_close(a, b)
    _, doc = checkpoint.read_config(tmp_path / "r")
    assert doc["code_version"] == "test" and doc["episodes_done"] == 16 and doc["finished"]


def test_trained_team_beats_random_clearly():
    """A real learning test: 1200 episodes of a 3-agent team on the 3-house disaster-relief scenario."""
    p = presets.get_preset("disaster-relief")
    sc = dataclasses.replace(p.scenario, horizon=20).validate()
    lp = LearnerParams(hidden=(64,), num_envs=8, learning_starts=500)
    cfg = TrainConfig(sc, presets.uniform_team(3), episodes=1200, seed=0, learner=lp, reward="system").validate()
    tr = train([cfg])
    ec = EvalConfig(trials=1000)
    team = evaluate_nets(tr.online, [cfg.team], sc, ec)[0].summary()
    rand = evaluate_baselines(sc, cfg.team, ec)["random"].summary()
    assert team["ci95"][0] > rand["ci95"][1], (team, rand)  # statistically clear
    assert team["mean"] > rand["mean"] + 1.0, (team, rand)  # and wide: ~30% above random


def test_epsilon_schedule_and_rolling_stats():
    lp = LearnerParams(eps_start=1.0, eps_end=0.1, eps_fraction=0.5)
    assert epsilon_at(lp, 0, 100) == 1.0
    assert epsilon_at(lp, 25, 100) == pytest.approx(0.55)
    assert epsilon_at(lp, 50, 100) == pytest.approx(0.1) == epsilon_at(lp, 99, 100)
    x = np.random.default_rng(0).normal(size=57)
    m, s = rolling(x, 20)
    for i in (0, 5, 19, 20, 56):
        w = x[max(0, i - 19): i + 1]
        assert m[i] == pytest.approx(w.mean()) and s[i] == pytest.approx(w.std(), abs=1e-9)


def test_curve_table_has_rolling_columns():
    tr = train([small_config(7)])
    rows = curve_table(tr.curves[0])
    assert len(rows) == 16 and rows[0]["episode"] == 0
    assert {"system_score_mean20", "belief_reward_std20", "belief_reward_a2", "epsilon"} <= set(rows[0])


def test_stacking_rejects_mismatched_runs():
    a = small_config(0)
    b = dataclasses.replace(a, episodes=32).validate()
    with pytest.raises(ValueError, match="stacked"):
        Trainer([a, b])


@pytest.mark.parametrize("field,value", [("episodes", 0), ("reward", "money"), ("seed", -1)])
def test_bad_train_config_names_the_field(field, value):
    with pytest.raises(SpecError) as e:
        dataclasses.replace(small_config(), **{field: value}).validate()
    assert field in str(e.value)
