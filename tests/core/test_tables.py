"""Tables: every last axis is a distribution; the family's shape; MADP FireFighting exactly."""

from __future__ import annotations

import numpy as np
import pytest
from core_strategies import madp_house, scenarios
from hypothesis import given, settings
from hypothesis import strategies as st

from core.model import rng
from core.model.tables import (
    FIRE,
    build_tables,
    capability_effect,
    channel_matrix,
    initial_table,
)
from core.spec.presets import DISASTER_RELIEF, FIREFIGHTING_CLASSIC
from core.spec.specs import ScenarioSpec, TransitionParams


@settings(max_examples=80, deadline=None)
@given(s=scenarios(), n=st.integers(1, 4), heavy=st.none() | st.booleans())
def test_every_table_is_a_distribution(s, n, heavy):
    t = build_tables(s, n, heavy)
    L, D = s.levels, s.demands
    assert t.fire.shape == (5 * n + 1, 2, L, L)
    assert t.rescue.shape == (5 * n + 1, L, L, L)
    assert t.obs.shape[:3] == (D, 6, L)
    assert t.comm.shape == (6, 3)
    assert t.initial.shape == (D, L)
    for name in ("fire", "rescue", "obs", "comm", "initial"):
        a = getattr(t, name)
        assert np.isfinite(a).all(), name
        assert (a >= 0).all(), name
        np.testing.assert_allclose(a.sum(-1), 1.0, atol=1e-12, err_msg=name)
    # Fire moves at most one level per step unless put out at once; rescue never grows.
    assert np.triu(t.rescue, 1).sum() == 0
    assert np.triu(t.fire, 2).sum() == 0


def test_firefighting_classic_is_madp_exactly():
    t = build_tables(FIREFIGHTING_CLASSIC, 2)
    for k in range(t.kmax + 1):  # capability 1 each: k = number of agents at the house
        for nb in (0, 1):
            for level in range(3):
                np.testing.assert_allclose(t.fire[k, nb, level], madp_house(level, k, bool(nb)), atol=1e-15,
                                           err_msg=f"k={k} nb={nb} level={level}")
    # The DESIGN.md table spelled out.
    np.testing.assert_allclose(t.fire[0, 1, 1], [0, 0.2, 0.8], atol=1e-15)
    np.testing.assert_allclose(t.fire[0, 0, 1], [0, 0.6, 0.4], atol=1e-15)
    np.testing.assert_allclose(t.fire[0, 0, 0], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(t.fire[1, 1, 2], [0, 0.6, 0.4], atol=1e-15)
    np.testing.assert_allclose(t.fire[1, 0, 2], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(t.fire[2, 1, 2], [1, 0, 0], atol=1e-15)
    # Observations: Flames with 0.2 / 0.5 / 0.8 at level 0 / 1 / 2, whatever the sensing.
    assert t.obs.shape == (1, 6, 3, 2)
    np.testing.assert_allclose(t.obs[0, :, :, 1], np.broadcast_to([0.2, 0.5, 0.8], (6, 3)), atol=1e-15)
    np.testing.assert_allclose(t.obs[0, :, :, 0], np.broadcast_to([0.8, 0.5, 0.2], (6, 3)), atol=1e-15)
    np.testing.assert_allclose(t.initial, [[1 / 3, 1 / 3, 1 / 3]])  # uniform over joint fire levels
    assert not channel_matrix(FIREFIGHTING_CLASSIC.comm.channel, 2).any()  # no messages
    assert FIREFIGHTING_CLASSIC.discount == 1.0 and FIREFIGHTING_CLASSIC.system_reward == "negative_fire"


def test_flames_levels_beyond_two_are_like_two():
    s = ScenarioSpec(levels=5, rescue=False, observation={"model": "flames"}).validate()
    np.testing.assert_allclose(build_tables(s, 1).obs[0, 3, :, 1], [0.2, 0.5, 0.8, 0.8, 0.8])


def test_capability_effect_family():
    k = np.arange(1, 11)
    for level in (1, 2, 4):
        p = capability_effect(0.5, k, level, 1.0)
        assert (np.diff(p) > 0).all()  # more capability, more chance
    p_by_level = capability_effect(0.5, 2, np.arange(1, 5), 1.0)
    assert (np.diff(p_by_level) < 0).all()  # worse fires are harder
    np.testing.assert_allclose(capability_effect(0.5, 4, 4, 1.0), 0.5)  # k = l: one unit's chance
    np.testing.assert_allclose(capability_effect(0.3, 3, 2, 0.0), 1 - 0.7**3)  # exponent 0: level plays no part


def test_disaster_relief_fire_and_rescue_shape():
    t = build_tables(DISASTER_RELIEF, 3)
    L = DISASTER_RELIEF.levels
    # No capability: fire grows, faster with a burning neighbour; 0 with no neighbour stays 0.
    assert t.fire[0, 0, 0, 0] == 1.0
    for level in range(1, L - 1):
        assert t.fire[0, 1, level, level + 1] == pytest.approx(0.8)
        assert t.fire[0, 0, level, level + 1] == pytest.approx(0.4)
    # With capability the chance to go down grows with k and shrinks with the level.
    down = np.array([[t.fire[k, 0, level, level - 1] for level in range(1, L)] for k in range(1, 16)])
    assert (np.diff(down, axis=0) > 0).all() and (np.diff(down, axis=1) < 0).all()
    assert t.fire[1, 1, 2, 1] < t.fire[1, 0, 2, 1]  # a burning neighbour makes it harder
    # Rescue never grows and is hindered by fire.
    r_down = np.array([t.rescue[4, f, 2, 1] for f in range(L)])
    assert (np.diff(r_down) < 0).all()
    np.testing.assert_allclose(r_down[-1] / r_down[0], 0.5)  # fire_hindrance 0.5 at the top fire level
    assert (t.rescue[0] == np.eye(L)).all()  # nobody rescuing: nothing changes


def test_extinguish_capability():
    s = ScenarioSpec(transition=TransitionParams(extinguish_capability=4)).validate()
    t = build_tables(s, 2)
    assert (t.fire[4:, :, :, 0] == 1).all()
    assert (t.fire[3, :, 2, 0] == 0).all()


def test_observation_accuracy_and_wrong_levels():
    t = build_tables(DISASTER_RELIEF, 1)
    L = DISASTER_RELIEF.levels
    for s in range(6):
        acc = 0.5 + 0.09 * s
        for d in range(2):
            np.testing.assert_allclose(np.diag(t.obs[d, s]), acc)
            for level in range(L):
                row = t.obs[d, s, level]
                wrong = [x for x in (level - 1, level + 1) if 0 <= x < L]
                np.testing.assert_allclose(row[wrong], (1 - acc) / len(wrong))
                far = [x for x in range(L) if abs(x - level) > 1]
                assert (row[far] == 0).all()


def test_comm_table():
    t = build_tables(DISASTER_RELIEF, 1)
    rel = 0.5 + 0.09 * np.arange(6)
    np.testing.assert_allclose(t.comm[:, 0], rel)
    np.testing.assert_allclose(t.comm[:, 1], 0.5 * (1 - rel))
    np.testing.assert_allclose(t.comm[:, 2], 0.5 * (1 - rel))


def test_initial_heavy_is_top_two_levels():
    np.testing.assert_allclose(initial_table(DISASTER_RELIEF, heavy=True), [[0, 0, 0, 0.5, 0.5]] * 2)
    np.testing.assert_allclose(initial_table(DISASTER_RELIEF, heavy=False), np.full((2, 5), 0.2))
    s = ScenarioSpec(levels=2, initial="heavy").validate()
    np.testing.assert_allclose(initial_table(s)[FIRE], [0, 1])


def test_channel_matrix():
    assert channel_matrix("all", 3).sum() == 6 and not channel_matrix("all", 3).diagonal().any()
    assert not channel_matrix("none", 4).any()
    ring = channel_matrix("ring", 5)
    assert (ring.sum(1) == 2).all() and ring[0, 1] and ring[0, 4] and not ring[0, 2]
    assert not channel_matrix("ring", 1).any()
    assert channel_matrix("ring", 2).sum() == 2


def test_categorical_never_picks_trailing_zero_probability():
    probs = np.array([0.3, 0.4, 1.0 - 0.3 - 0.4, 0.0])  # a row built as the tables build theirs
    assert np.cumsum(probs)[2] < 1.0  # the rounding that made this matter
    u = np.array([1.0 - 2.0**-53, 0.0, 0.299, 0.301])  # 1 - 2^-53 is the largest uniform core.model.rng draws
    np.testing.assert_array_equal(rng.categorical(u, np.broadcast_to(probs, (4, 4))), [2, 0, 0, 1])
    # Zero-probability entries in the middle and at the front are skipped.
    np.testing.assert_array_equal(rng.categorical(np.array([0.0, 0.5, 0.99]), np.array([[0, 0.5, 0, 0.5]] * 3)),
                                  [1, 3, 3])


def test_rng_is_a_pure_function_of_keys():
    keys = rng.seed_keys(7, 4)
    a = rng.uniform(keys, 3, (5, 2))
    assert a.shape == (4, 5, 2) and (a >= 0).all() and (a < 1).all()
    np.testing.assert_array_equal(a, rng.uniform(keys, 3, (5, 2)))
    np.testing.assert_array_equal(a[2], rng.uniform(keys[2:3], 3, (5, 2))[0])  # rows never interact
    np.testing.assert_array_equal(rng.seed_keys(7, np.array([2, 3])), keys[2:])
    assert not np.array_equal(a, rng.uniform(keys, 4, (5, 2)))  # streams differ
    assert not np.array_equal(keys, rng.seed_keys(8, 4))
    big = rng.uniform(rng.seed_keys(1, 1), 0, (20000,))[0]
    assert abs(big.mean() - 0.5) < 5 * np.sqrt(1 / 12 / 20000)
