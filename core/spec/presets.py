"""Named scenarios and teams: MADP's FireFighting, the disaster-relief scenario,
and the paper's teams (Sec. III). A preset is a (scenario, team) pair plus the
training reward it is meant to use."""

from __future__ import annotations

from dataclasses import dataclass, replace

from core.spec.specs import AgentSpec, CommParams, ObservationParams, ScenarioSpec, TeamSpec, TransitionParams

# MADP ProblemFireFighting: 3 levels, capability 1 each, 2 agents put any fire out,
# Flames/NoFlames observations, reward -sum of fire levels, no discount, no messages.
FIREFIGHTING_CLASSIC = ScenarioSpec(
    houses=3,
    levels=3,
    rescue=False,
    horizon=10,
    discount=1.0,
    initial="random",
    system_reward="negative_fire",
    transition=TransitionParams(
        spread_neighbour=0.8, spread_alone=0.4, effect_neighbour=0.6, effect_alone=1.0,
        level_exponent=0.0, extinguish_capability=2,
    ),
    observation=ObservationParams(model="flames"),
    comm=CommParams(channel="none"),
    name="firefighting-classic",
).validate()

DISASTER_RELIEF = ScenarioSpec(houses=3, levels=5, rescue=True, horizon=30, discount=0.95,
                               name="disaster-relief").validate()

# Fig. 5: 6 regular + 2 auxiliary houses, 4 agents.
DISASTER_RELIEF_AUX = replace(DISASTER_RELIEF, houses=8, auxiliary=2, name="disaster-relief-aux").validate()

SCENARIOS: dict[str, ScenarioSpec] = {
    s.name: s for s in (FIREFIGHTING_CLASSIC, DISASTER_RELIEF, DISASTER_RELIEF_AUX)
}

# Sec. III-A: 3 agents, mean fire and rescue capability 2, sensing and comm 2.
# n_h = number of agents below the mean; the rest keep the mean at 2.
FIG4_CAPS = {
    0: [(2, 2), (2, 2), (2, 2)],
    1: [(1, 1), (3, 2), (2, 3)],
    2: [(1, 1), (1, 1), (4, 4)],
    3: [(2, 2), (2, 2), (2, 2)],
}
NOISY_THETA = 5.0  # Eq. 7 inverse temperature of the "human-like" agents (docs/model.md)


def fig4_team(n_h: int, noisy: bool = False, theta: float = NOISY_THETA) -> TeamSpec:
    agents = []
    for i, (f, r) in enumerate(FIG4_CAPS[n_h]):
        # The n_h lower-capability agents come first; in n_h = 3 all three are the "lower" ones.
        is_low = i < n_h
        agents.append(AgentSpec(fire=f, rescue=r, sensing=2, comm=2,
                                theta=theta if (noisy and is_low) else None, name=f"a{i}"))
    return TeamSpec(tuple(agents), name=f"fig4-nh{n_h}{'-noisy' if noisy else ''}").validate()


def uniform_team(n: int, **agent) -> TeamSpec:
    return TeamSpec(tuple(AgentSpec(name=f"a{i}", **agent) for i in range(n))).validate()


@dataclass(frozen=True)
class Preset:
    name: str
    scenario: ScenarioSpec
    team: TeamSpec
    reward: str = "belief"  # training reward: belief | system
    description: str = ""


def _presets() -> dict[str, Preset]:
    out = [
        Preset("firefighting-classic", FIREFIGHTING_CLASSIC, uniform_team(2, fire=1, rescue=0), "system",
               "MADP ProblemFireFighting: 2 agents, 3 houses, 3 fire levels."),
        Preset("disaster-relief", DISASTER_RELIEF, fig4_team(1), "belief",
               "3 houses with fire and rescue demands 0..4, the n_h = 1 team of Fig. 4."),
        Preset("disaster-relief-aux", DISASTER_RELIEF_AUX, uniform_team(4), "belief",
               "6 regular + 2 auxiliary houses, 4 agents with capabilities 2 (Fig. 5)."),
    ]
    for n_h in range(4):
        for noisy in (False, True):
            t = fig4_team(n_h, noisy)
            desc = f"Fig. 4{'b' if noisy else 'a'}: n_h = {n_h}" + (" with the lower agents noisy" if noisy else "")
            out.append(Preset(t.name, DISASTER_RELIEF, t, "belief", desc))
    return {p.name: p for p in out}


PRESETS: dict[str, Preset] = _presets()


def get_preset(name: str) -> Preset:
    if name not in PRESETS:
        raise KeyError(f"preset: unknown {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]
