"""Batched environment: frequencies match the declared tables; seeding; events; rewards."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from core_strategies import assert_frequencies

from core.learning.inputs import observation_vector
from core.model import env as E
from core.model import rng
from core.model.reference import Message, reference_belief_update, reference_transition_probs
from core.model.tables import CORRUPTED, FIRE, INTACT, LOST, RESCUE
from core.spec.presets import DISASTER_RELIEF, DISASTER_RELIEF_AUX, FIREFIGHTING_CLASSIC, fig4_team, uniform_team
from core.spec.specs import AgentSpec, ScenarioSpec, TeamSpec

MIXED = TeamSpec((AgentSpec(fire=1, rescue=0, sensing=0, comm=0), AgentSpec(fire=3, rescue=2, sensing=2, comm=3),
                  AgentSpec(fire=5, rescue=5, sensing=5, comm=5))).validate()


def random_state(params: E.EnvParams, seed: int) -> E.EnvState:
    """A state with uniformly random true levels (auxiliary houses too when active) and the initial beliefs."""
    r = np.random.default_rng(seed)
    s = params.scenario
    state = E.reset(rng.seed_keys(seed, params.batch), params)
    levels = r.integers(0, s.levels, (params.batch, s.houses, s.demands))
    if not params.aux_active:
        levels[:, params.aux] = 0
    return replace(state, levels=levels)


@pytest.mark.parametrize(("scenario", "team", "evaluation"), [
    (DISASTER_RELIEF, MIXED, False),
    (FIREFIGHTING_CLASSIC, uniform_team(2, fire=1, rescue=0), False),
    (DISASTER_RELIEF_AUX, uniform_team(4), True),
])
def test_transition_frequencies_match_tables(scenario, team, evaluation):
    B = 4000
    params = E.make_params(scenario, team, B, evaluation=evaluation)
    state = random_state(params, 11)
    r = np.random.default_rng(12)
    actions = r.integers(0, scenario.houses, (B, team.n))
    new, _ = E.step(state, actions, params)
    L, D = scenario.levels, scenario.demands
    caps = params.caps[0]
    # Group samples by (demand, current level, joint capability, context) and compare with the tables.
    counts, expected, var = (np.zeros((D, L, 16, L, L)) for _ in range(3))
    for b in range(B):
        probs = reference_transition_probs(state.levels[b], actions[b], caps, params.tables, scenario,
                                           params.aux_active)
        k = E.joint_capability(actions[b:b + 1], params.caps[b:b + 1], scenario.houses)[0]
        for h in range(scenario.houses):
            for d in range(D):
                fire = state.levels[b, h, FIRE]
                nb = any(state.levels[b, g, FIRE] > 0 for g in (h - 1, h + 1) if 0 <= g < scenario.houses)
                ctx = int(nb) if d == FIRE else fire
                key = (d, state.levels[b, h, d], min(k[h, d], 15), ctx)
                counts[key][new.levels[b, h, d]] += 1
                expected[key] += probs[h, d]
                var[key] += probs[h, d] * (1 - probs[h, d])
    assert_frequencies(counts, expected, var, what=f"transitions of {scenario.name}")


def test_transition_rows_are_the_tables():
    params = E.make_params(DISASTER_RELIEF, MIXED, 1)
    t = params.tables
    levels = np.array([[3, 2], [0, 4], [1, 1]])
    probs = reference_transition_probs(levels, [0, 0, 2], params.caps[0], t, DISASTER_RELIEF)
    np.testing.assert_array_equal(probs[0, FIRE], t.fire[1 + 3, 0, 3])  # neighbour house 1 is out
    np.testing.assert_array_equal(probs[0, RESCUE], t.rescue[0 + 2, 3, 2])
    np.testing.assert_array_equal(probs[1, FIRE], t.fire[0, 1, 0])  # no capability, neighbours burn
    np.testing.assert_array_equal(probs[2, FIRE], t.fire[5, 0, 1])


@pytest.mark.parametrize("scenario", [DISASTER_RELIEF, FIREFIGHTING_CLASSIC])
def test_observation_frequencies_match_tables(scenario):
    B = 3000
    team = MIXED if scenario.rescue else TeamSpec(MIXED.agents[:2]).validate()
    params = E.make_params(scenario, team, B)
    state = random_state(params, 21)
    actions = np.random.default_rng(22).integers(0, scenario.houses, (B, team.n))
    new, info = E.step(state, actions, params)
    t = params.tables
    D, L, Z = scenario.demands, scenario.levels, t.n_obs
    counts, expected = np.zeros((D, 6, L, Z)), np.zeros((D, 6, L, Z))
    for b in range(B):
        for i in range(team.n):
            s_i = params.sensing[b, i]
            for d in range(D):
                level = new.levels[b, actions[b, i], d]  # agents observe the state after the transition
                counts[d, s_i, level, info.obs[b, i, d]] += 1
                expected[d, s_i, level] += t.obs[d, s_i, level]
    assert_frequencies(counts, expected, what=f"observations of {scenario.name}")


def test_message_outcome_frequencies_match_tables():
    B = 6000
    params = E.make_params(DISASTER_RELIEF, MIXED, B)
    t = params.tables
    n, Z = 3, t.n_obs
    obs = np.random.default_rng(31).integers(0, Z, (B, n, 2))
    keys = rng.derive(rng.seed_keys(31, B), 1)
    heard, heard_obs = E.communicate(obs, keys, params)
    assert not heard[:, np.arange(n), np.arange(n)].any()  # nobody messages itself
    same = (heard_obs == obs[:, None, :, :]).all(-1)
    for j, c in enumerate(params.comm[0]):
        p = t.comm[c]
        for i in range(n):
            if i == j:
                continue
            h, kept = heard[:, i, j], same[:, i, j]
            # Arrived: intact or corrupted. Kept the sender's observation: intact, or corrupted into the same.
            p_kept = p[INTACT] + p[CORRUPTED] / Z**2
            counts = np.array([h.sum(), (h & kept).sum(), (h & ~kept).sum()])
            probs = np.array([p[INTACT] + p[CORRUPTED], p_kept, p[CORRUPTED] * (1 - 1 / Z**2)])
            assert_frequencies(counts, B * probs, B * probs * (1 - probs), what=f"link {j}->{i}")
            assert_frequencies(np.array([(~h).sum()]), np.array([B * p[LOST]]),
                               np.array([B * p[LOST] * (1 - p[LOST])]), what="lost")
    # A corrupted observation is uniform over all outcomes, per demand.
    changed = heard & ~same
    z = heard_obs[changed]
    for d in range(2):
        counts = np.bincount(z[:, d], minlength=Z)
        assert_frequencies(counts, np.full(Z, len(z) * (1 / Z)), what="corrupted observations")


@pytest.mark.parametrize("channel", ["none", "ring"])
def test_channel_topology_is_respected(channel):
    s = replace(DISASTER_RELIEF, comm=replace(DISASTER_RELIEF.comm, channel=channel)).validate()
    params = E.make_params(s, uniform_team(4, comm=5), 200)
    heard, _ = E.communicate(np.zeros((200, 4, 2), int), rng.seed_keys(1, 200), params)
    assert not (heard & ~params.adj[None]).any()
    if channel == "ring":
        assert heard[:, 0, 1].any() and heard[:, 0, 3].any()


@pytest.mark.parametrize("heavy", [False, True])
def test_initial_levels_match_tables(heavy):
    B = 5000
    s = replace(DISASTER_RELIEF, initial="heavy" if heavy else "random").validate()
    params = E.make_params(s, MIXED, B)
    state = E.reset(rng.seed_keys(41, B), params)
    L = s.levels
    for d in range(2):
        counts = np.bincount(state.levels[..., d].ravel(), minlength=L)
        assert_frequencies(counts, B * s.houses * params.tables.initial[d], what="initial levels")
    if heavy:
        assert (state.levels >= 3).all()
    np.testing.assert_array_equal(state.belief[0, 0], np.broadcast_to(params.tables.initial, (3, 2, L)))


def test_auxiliary_houses_training_and_evaluation():
    s, team = DISASTER_RELIEF_AUX, uniform_team(4)
    train = E.make_params(s, team, 50)
    state = E.reset(rng.seed_keys(5, 50), train)
    r = np.random.default_rng(5)
    for _ in range(6):
        assert (state.levels[:, 6:] == 0).all()
        state, _ = E.step(state, r.integers(0, 8, (50, 4)), train)
    assert (state.levels[:, 6:] == 0).all()
    ev = E.make_params(s, team, 50, evaluation=True)
    state = E.reset(rng.seed_keys(5, 50), ev)
    assert (state.levels[:, 6:] == 4).all()
    # Agents never learned auxiliary houses can burn: they believe them at 0.
    assert (state.belief[:, :, 6:, :, 0] == 1).all()
    state, _ = E.step(state, np.zeros((50, 4), int), ev)  # nobody there: the fire stays at the top or spreads
    assert (state.levels[:, 6:, FIRE] == 4).all()


def test_sudden_event_puts_every_fire_at_the_top():
    s = replace(DISASTER_RELIEF, sudden_event=3).validate()
    team = fig4_team(1)
    for evaluation in (False, True):
        params = E.make_params(s, team, 20, evaluation=evaluation)
        state = E.reset(rng.seed_keys(6, 20), params)
        tops = []
        for _ in range(4):
            state, _ = E.step(state, np.ones((20, 3), int), params)
            tops.append((state.levels[..., FIRE] == 4).all())
        assert tops[2] == evaluation  # step 3, only in evaluation
        assert params.completion_after == (3 if evaluation else 0)


def test_same_seed_same_trajectory_and_rows_are_independent():
    teams = [fig4_team(1), fig4_team(2)]
    params = E.make_params(DISASTER_RELIEF, teams, 3)
    keys = rng.seed_keys(99, 6)

    def run(params, keys, actions):
        state = E.reset(keys, params)
        out = []
        for a in actions:
            state, info = E.step(state, a, params)
            out.append((state.levels, state.belief, info.obs, info.heard, info.belief_reward, info.system_reward))
        return out

    actions = np.random.default_rng(1).integers(0, 3, (8, 6, 3))
    a, b = run(params, keys, actions), run(params, keys, actions)
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v)
    c = run(params, rng.seed_keys(100, 6), actions)
    assert any(not np.array_equal(x[0], y[0]) for x, y in zip(a, c, strict=True))
    # Row 4 (team 2's second episode) is the same trajectory when that team runs alone.
    alone = E.make_params(DISASTER_RELIEF, teams[1], 1)
    d = run(alone, keys[4:5], actions[:, 4:5])
    for x, y in zip(a, d, strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(np.asarray(u)[4:5], v)


def test_env_beliefs_are_the_reference_update_of_what_was_delivered():
    s, team = DISASTER_RELIEF_AUX, TeamSpec(tuple(
        AgentSpec(fire=f, rescue=r, sensing=se, comm=c, u=u) for f, r, se, c, u in
        [(1, 2, 0, 5, 0.0), (3, 0, 5, 1, 0.3), (2, 2, 2, 2, 0.05), (0, 4, 4, 0, 2.0)])).validate()
    B = 4
    params = E.make_params(s, team, B, evaluation=True)
    state = E.reset(rng.seed_keys(3, B), params)
    r = np.random.default_rng(3)
    inert = params.aux
    for _ in range(5):
        actions = r.integers(0, s.houses, (B, 4))
        keys = E.step_keys(state)
        new, info = E.step(state, actions, params)
        _, heard_obs = E.communicate(info.obs, keys, params)
        for b in range(B):
            for i in range(4):
                ag = team.agents[i]
                msgs = [Message(j, int(actions[b, j]), tuple(params.caps[b, j]), int(params.sensing[b, j]),
                                int(params.comm[b, j]), tuple(heard_obs[b, i, j]))
                        for j in range(4) if j != i and info.heard[b, i, j]]
                ref = reference_belief_update(state.belief[b, i], int(actions[b, i]), params.caps[b, i], ag.sensing,
                                              ag.u, info.obs[b, i], msgs, params.tables, inert)
                np.testing.assert_allclose(new.belief[b, i], ref, rtol=0, atol=1e-10)
        state = new


def test_belief_reward_eq6():
    b = np.zeros((1, 1, 2, 2, 5))
    b[..., 0] = 1.0
    b_th, w = np.array([[0.9]]), np.array([[0.4]])
    assert E.belief_reward(b, b_th, w)[0, 0] == 1.0  # all tasks done: the full reward
    b[0, 0, 1, 1] = [0.5, 0.5, 0, 0, 0]
    assert E.belief_reward(b, b_th, w)[0, 0] == pytest.approx(0.4 * 0.75)  # 75 % done -> 30 %
    assert E.belief_reward(b, np.array([[0.5]]), w)[0, 0] == 1.0  # b_th is inclusive
    assert E.belief_reward(b, b_th, np.array([[0.0]]))[0, 0] == 0.0


def test_system_reward():
    levels = np.array([[[0, 0], [0, 0]], [[0, 1], [0, 0]], [[2, 0], [1, 0]]])
    full = replace(DISASTER_RELIEF, system_w=0.0).validate()
    np.testing.assert_allclose(E.system_reward(levels, full), [1, 0, 0])  # reward on full completion ("full")
    s = replace(DISASTER_RELIEF, system_w=0.4).validate()
    np.testing.assert_allclose(E.system_reward(levels, s), [1, 0.4 * 0.75, 0.4 * 0.5])
    ff = levels[..., :1]
    np.testing.assert_allclose(E.system_reward(ff, FIREFIGHTING_CLASSIC), [0, 0, -3])  # MADP: -sum of fire levels


def test_completion_step():
    params = E.make_params(FIREFIGHTING_CLASSIC, uniform_team(2, fire=1, rescue=0), 2)
    state = E.reset(rng.seed_keys(0, 2), params)
    state = replace(state, levels=np.array([[[0], [0], [0]], [[2], [2], [2]]]))
    state, info = E.step(state, np.zeros((2, 2), int), params)
    assert state.completion[0] == 1 and state.completion[1] == -1
    np.testing.assert_allclose(info.system_reward, [0, -4])  # house 0 put out, 1 spreads or stays, ...
    state, _ = E.step(state, np.zeros((2, 2), int), params)
    assert state.completion[0] == 1  # the first step, kept


def test_bad_inputs_raise_clear_errors():
    params = E.make_params(DISASTER_RELIEF, MIXED, 2)
    state = E.reset(rng.seed_keys(0, 2), params)
    with pytest.raises(ValueError, match="actions"):
        E.step(state, np.full((2, 3), 3), params)
    with pytest.raises(ValueError, match="actions"):
        E.step(state, np.zeros((2, 2), int), params)
    with pytest.raises(ValueError, match="keys"):
        E.reset(rng.seed_keys(0, 3), params)
    with pytest.raises(ValueError, match="same number of agents"):
        E.make_params(DISASTER_RELIEF, [MIXED, uniform_team(2)], 1)


def test_observation_vector_is_the_flat_belief():
    params = E.make_params(ScenarioSpec(houses=2).validate(), MIXED, 2)
    state = E.reset(rng.seed_keys(0, 2), params)
    v = observation_vector(state.belief)
    assert v.shape == (2, 3, 2 * 2 * 5)
    np.testing.assert_array_equal(v[1, 2], state.belief[1, 2].ravel())
