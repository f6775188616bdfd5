"""Request models of scenarios, teams, learner parameters and training configs.

Every field is optional: omitted fields take the preset's value (when the body
names a preset) or the core default. The bounds are the core's (core.specs,
core.learner); the core validates again after merging, for cross-field rules
(auxiliary < houses, sudden_event <= horizon, ...), and its `SpecError`s come
back as 422 naming the field.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from core.specs import CAPABILITY_MAX

from .common import Bool, FloatIn, IntIn, Label, PresetName, Seed, Strict

Cap = IntIn(0, CAPABILITY_MAX)
Unit = FloatIn(0.0, 1.0)
MAX_EPISODES = 100_000
MAX_TRIALS = 100_000


class AgentIn(Strict):
    fire: Cap = Field(None, description="fire-fighting capability 0..5")
    rescue: Cap = Field(None, description="rescue capability 0..5")
    sensing: Cap = Field(None, description="sensing capability 0..5")
    comm: Cap = Field(None, description="communication capability 0..5")
    theta: FloatIn(0.0, 1e6) | None = Field(None, description="Eq. 7 inverse temperature; null = rational")
    b_th: FloatIn(0.0, 1.0, lo_open=True) = Field(None, description="belief reward threshold in (0, 1]")
    u: FloatIn(0.0, 100.0) = Field(None, description="uniform prior added to the predicted belief")
    w: Unit = Field(None, description="partial-credit weight in [0, 1]")
    name: Label = None


class TeamIn(Strict):
    agents: list[AgentIn] = Field(None, min_length=1, max_length=16)
    name: Label = None


class TransitionIn(Strict):
    spread_neighbour: Unit = None
    spread_alone: Unit = None
    effect_neighbour: Unit = None
    effect_alone: Unit = None
    level_exponent: FloatIn(0.0, 4.0) = None
    extinguish_capability: IntIn(1, 200) | None = None
    rescue_effect: Unit = None
    fire_hindrance: Unit = None


class ObservationIn(Strict):
    model: Literal["levels", "flames"] = None
    base_accuracy: Unit = None
    accuracy_slope: Unit = None


class CommIn(Strict):
    channel: Literal["all", "none", "ring"] = None
    base_reliability: Unit = None
    reliability_slope: Unit = None
    corrupt_share: Unit = None


class ScenarioIn(Strict):
    houses: IntIn(1, 32) = None
    auxiliary: IntIn(0, 31) = None
    levels: IntIn(2, 10) = None
    rescue: Bool = None
    horizon: IntIn(1, 500) = None
    discount: Unit = None
    initial: Literal["random", "heavy"] = None
    sudden_event: IntIn(1, 500) | None = None
    deadline: IntIn(1, 500) | None = None
    system_reward: Literal["completion", "negative_fire"] = None
    system_w: Unit = None
    transition: TransitionIn = None
    observation: ObservationIn = None
    comm: CommIn = None
    name: Label = None


class LearnerIn(Strict):
    hidden: list[IntIn(1, 1024)] = Field(None, min_length=1, max_length=4)
    lr: FloatIn(0.0, 1.0, lo_open=True) = None
    batch_size: IntIn(1, 4096) = None
    buffer_size: IntIn(1, 1_000_000) = None
    learning_starts: IntIn(0, 1_000_000) = None
    train_every: IntIn(1, 1000) = None
    target_every: IntIn(1, 1_000_000) = None
    eps_start: Unit = None
    eps_end: Unit = None
    eps_fraction: Unit = None
    num_envs: IntIn(1, 1024) = None
    gamma: Unit | None = None


class ConfigIn(Strict):
    """A TrainConfig; with a preset, the fields given override the preset's."""

    scenario: ScenarioIn = None
    team: TeamIn = None
    episodes: IntIn(1, MAX_EPISODES) = None
    seed: Seed = None
    reward: Literal["belief", "system"] = None
    learner: LearnerIn = None
    preset: PresetName | Literal[""] = None


class EvaluationIn(Strict):
    """An evaluation protocol; omitted fields take the scenario's values."""

    trials: IntIn(1, MAX_TRIALS) = Field(2000, description="evaluation trials, 1..100000")
    seed: Seed = None
    sudden_event: IntIn(1, 500) | None = Field(None, description="step at which every fire jumps to the top level")
    deadline: IntIn(1, 500) | None = Field(None, description="failure if not all demands are 0 by this step")
    horizon: IntIn(1, 500) | None = None
    auxiliary: Bool | None = Field(None, description="auxiliary houses start at the top level (default: if any)")
    heavy: Bool = Field(False, description="heavy initial demands (levels >= 3)")
