"""Shared hypothesis strategies and statistical checks for the core tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from core.spec.specs import AgentSpec, CommParams, ObservationParams, ScenarioSpec, TeamSpec, TransitionParams

prob = st.floats(0.0, 1.0, allow_nan=False)


@st.composite
def scenarios(draw, max_houses: int = 5, max_levels: int = 6) -> ScenarioSpec:
    """Any valid scenario (small enough for fast tests)."""
    houses = draw(st.integers(1, max_houses))
    rescue = draw(st.booleans())
    model = "flames" if (not rescue and draw(st.booleans())) else "levels"
    base_a = draw(prob)
    base_r = draw(prob)
    tr = TransitionParams(
        spread_neighbour=draw(prob), spread_alone=draw(prob), effect_neighbour=draw(prob), effect_alone=draw(prob),
        level_exponent=draw(st.floats(0.0, 4.0)), extinguish_capability=draw(st.none() | st.integers(1, 30)),
        rescue_effect=draw(prob), fire_hindrance=draw(prob),
    )
    return ScenarioSpec(
        houses=houses,
        auxiliary=draw(st.integers(0, houses - 1)),
        levels=draw(st.integers(2, max_levels)),
        rescue=rescue,
        initial=draw(st.sampled_from(["random", "heavy"])),
        transition=tr,
        observation=ObservationParams(model, base_a, draw(st.floats(0.0, (1.0 - base_a) / 5))),
        comm=CommParams(draw(st.sampled_from(["all", "none", "ring"])), base_r,
                        draw(st.floats(0.0, (1.0 - base_r) / 5)), draw(prob)),
    ).validate()


@st.composite
def agents(draw) -> AgentSpec:
    cap = st.integers(0, 5)
    return AgentSpec(
        fire=draw(cap), rescue=draw(cap), sensing=draw(cap), comm=draw(cap),
        theta=draw(st.none() | st.floats(0.0, 1e6)), b_th=draw(st.floats(1e-6, 1.0)),
        u=draw(st.floats(0.0, 100.0)), w=draw(prob),
    ).validate()


@st.composite
def teams(draw, max_agents: int = 4) -> TeamSpec:
    return TeamSpec(tuple(draw(st.lists(agents(), min_size=1, max_size=max_agents)))).validate()


def assert_frequencies(counts: np.ndarray, expected: np.ndarray, variance: np.ndarray | None = None,
                       sigmas: float = 5.0, what: str = "") -> None:
    """Observed counts within `sigmas` standard deviations of their expectation, cell by cell.

    `expected` is the sum of the cell's probabilities over the samples and
    `variance` the sum of p (1 - p) (binomial when every sample has the same p).
    Cells of probability 0 must never be hit.
    """
    counts, expected = np.asarray(counts, float), np.asarray(expected, float)
    if variance is None:
        total = counts.sum(-1, keepdims=True)
        variance = expected * (1.0 - expected / np.maximum(total, 1.0))
    bound = sigmas * np.sqrt(np.asarray(variance, float)) + 1e-9
    bad = np.abs(counts - expected) > bound
    assert not bad.any(), (
        f"{what}: {int(bad.sum())} cells out of {sigmas} sigma, e.g. observed {counts[bad][:5]}, "
        f"expected {expected[bad][:5]}"
    )
    impossible = (expected == 0) & (counts > 0)
    assert not impossible.any(), f"{what}: an outcome of probability 0 occurred"


# MADP ProblemFireFighting::ComputeTransitionProb, one house (next-level distribution).
def madp_house(level: int, agents_here: int, neighbour_burning: bool, n_levels: int = 3) -> np.ndarray:
    p = np.zeros(n_levels)
    same, higher, lower = level, min(level + 1, n_levels - 1), max(level - 1, 0)
    if agents_here == 0:
        if neighbour_burning:
            p[same] += 0.2
            p[higher] += 0.8
        elif level == 0:
            p[0] = 1.0
        else:
            p[same] += 0.6
            p[higher] += 0.4
    elif agents_here == 1:
        if neighbour_burning:
            p[same] += 0.4
            p[lower] += 0.6
        elif level == 0:
            p[0] = 1.0
        else:
            p[lower] += 1.0
    else:
        p[0] = 1.0
    return p
