"""The PettingZoo ParallelEnv adapter: PettingZoo's own API test, rewards, seeding, truncation."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from core.model import env as E
from core.model import rng
from core.model.pettingzoo_env import HTParallelEnv
from core.spec.presets import DISASTER_RELIEF, get_preset, uniform_team
from core.spec.specs import AgentSpec, TeamSpec


@pytest.mark.parametrize(("preset", "reward", "evaluation"), [
    ("disaster-relief", "belief", False),
    ("firefighting-classic", "system", False),
    ("disaster-relief-aux", "belief", True),
])
def test_parallel_api(preset, reward, evaluation):
    p = get_preset(preset)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # PettingZoo reports soft API violations as warnings
        parallel_api_test(HTParallelEnv(p.scenario, p.team, reward=reward, seed=1, evaluation=evaluation),
                          num_cycles=200)


def test_spaces_and_observations():
    p = get_preset("disaster-relief")
    env = HTParallelEnv(p.scenario, p.team, seed=0)
    obs, infos = env.reset(seed=4)
    assert env.agents == ["a0", "a1", "a2"] == env.possible_agents
    space = env.observation_space("a0")
    assert space.shape == (3 * 2 * 5,) and space.dtype == np.float32
    assert env.action_space("a1").n == 3
    for a in env.agents:
        assert space.contains(obs[a])
        assert infos[a]["system_reward"] is None and infos[a]["t"] == 0


def test_reset_seed_is_the_trainers_first_episode_key():
    p = get_preset("disaster-relief")
    env = HTParallelEnv(p.scenario, p.team)
    env.reset(seed=12)
    params = E.make_params(p.scenario, p.team, 1)
    state = E.reset(rng.seed_keys(12, 1), params)
    actions = np.random.default_rng(0).integers(0, 3, (5, 3))
    for t in range(5):
        obs, rew, _, _, infos = env.step({a: int(actions[t, i]) for i, a in enumerate(env.possible_agents)})
        state, info = E.step(state, actions[t:t + 1], params)
        for i, a in enumerate(env.possible_agents):
            np.testing.assert_allclose(obs[a], state.belief[0, i].ravel().astype(np.float32))
            assert rew[a] == pytest.approx(info.belief_reward[0, i])
            assert infos[a]["system_reward"] == pytest.approx(info.system_reward[0])
    np.testing.assert_array_equal(env.state(), state.levels[0].ravel())


def test_same_seed_same_episode_and_next_episode_differs():
    p = get_preset("disaster-relief")
    env = HTParallelEnv(p.scenario, p.team)

    def episode(seed=None):
        env.reset(seed=seed)
        out = []
        while env.agents:
            obs, *_ = env.step({a: 1 for a in env.agents})
            out.append(np.stack([obs[a] for a in env.possible_agents]))
        return np.stack(out)

    a, b = episode(3), episode(3)
    np.testing.assert_array_equal(a, b)
    c = episode()  # episode 1 of seed 3
    assert not np.array_equal(a, c)
    env.reset(seed=3)
    env.reset()
    params = E.make_params(p.scenario, p.team, 1)
    np.testing.assert_array_equal(env._state.levels, E.reset(rng.seed_keys(3, np.array([1])), params).levels)


def test_truncation_at_horizon_and_system_reward_mode():
    s = replace(DISASTER_RELIEF, horizon=4).validate()
    env = HTParallelEnv(s, uniform_team(2), reward="system", seed=0)
    env.reset()
    for t in range(1, 5):
        _, rew, term, trunc, infos = env.step({a: 0 for a in env.agents})
        assert not any(term.values())
        assert all(trunc.values()) == (t == 4)
        assert len(set(rew.values())) == 1 and rew["a0"] == infos["a0"]["system_reward"]
    assert env.agents == []
    with pytest.raises(RuntimeError):
        env.step({"a0": 0, "a1": 0})


def test_bad_arguments():
    p = get_preset("disaster-relief")
    with pytest.raises(ValueError, match="reward"):
        HTParallelEnv(p.scenario, p.team, reward="money")
    env = HTParallelEnv(p.scenario, p.team, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="missing"):
        env.step({"a0": 0})
    unnamed = HTParallelEnv(p.scenario, TeamSpec((AgentSpec(), AgentSpec())), seed=0)
    assert unnamed.possible_agents == ["agent_0", "agent_1"]


def test_render_ansi_shows_truth_positions_and_beliefs():
    p = get_preset("fig4-nh1")
    e = HTParallelEnv(p.scenario, p.team, seed=3, render_mode="ansi")
    e.reset(seed=3)
    first = e.render()
    assert first.startswith("t=0") and "agents: -" in first
    e.step({a: i for i, a in enumerate(e.agents)})
    text = e.render()
    lines = text.splitlines()
    assert lines[0].startswith("t=1  system reward=")
    levels = e.state().reshape(p.scenario.houses, p.scenario.demands)
    for h in range(p.scenario.houses):
        assert f"house {h}: fire={levels[h, 0]} rescue={levels[h, 1]}  agents: {h}" in text
    assert sum("believes" in x for x in lines) == p.scenario.houses * p.team.n
    assert HTParallelEnv(p.scenario, p.team).render() is None  # no render mode: nothing
    with pytest.raises(ValueError, match="render_mode"):
        HTParallelEnv(p.scenario, p.team, render_mode="human")
