"""The learner's configuration: `LearnerParams` (every option documented and validated, the
field name in each error), the named learners (`LEARNERS`: one per algorithm, `DEFAULT_LEARNER` the
one a config gets when it names none), `TrainConfig` (one run: scenario, team, episodes, seed,
reward, learner) and the epsilon schedule. docs/model.md, "Learner", gives the defaults and the
measurements behind them.

`LearnerParams()` is the paper's Algorithm 1 with the defaults of docs/model.md's table; a config
that names no learner gets `LEARNERS[DEFAULT_LEARNER]`, and a learner given as a dict starts from
the named learner of its `algorithm` (the default's when it names none), so `{"algorithm": "paper"}`
is the paper's learner exactly and `{"lr": 1e-3}` the default learner with another step size."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from core.learning import inputs as agent_inputs
from core.spec.specs import (
    ScenarioSpec,
    SpecError,
    TeamSpec,
    _choice,
    _float,
    _from_dict,
    _int,
    scenario_from_dict,
    team_from_dict,
    to_dict,
)

REWARDS = ("belief", "system", "completion")  # completion: the system reward with system_w = 0
TARGETS = ("max", "double")  # max_a' Q_target(b', a') (Eq. 5), or Double DQN's Q_target(b', argmax Q_online)
LOSSES = ("mse", "huber", "hysteretic")
HORIZONS = ("infinite", "finite")
LR_SCHEDULES = ("constant", "linear")
# One module per algorithm (core/learning/algorithms/paper.py, vdn.py, guided.py, qmix.py, guided_qmix.py;
# core.learning.learner maps the names).
ALGORITHMS = ("paper", "vdn", "guided", "qmix", "guided_qmix")
GUIDE_TARGETS = ("state", "belief")
GUIDE_LOSSES = ("all", "centered")


@dataclass(frozen=True)
class LearnerParams:
    hidden: tuple[int, ...] = (64, 64)
    lr: float = 3e-4
    batch_size: int = 64
    buffer_size: int = 20_000  # transitions per agent
    learning_starts: int = 1_000  # transitions per agent before the first update
    train_every: int = 1  # environment steps per gradient update
    updates_per_step: int = 1  # gradient updates (minibatches) each time one is due
    target_every: int = 100  # gradient updates between target-network copies
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_fraction: float = 0.5  # share of the episodes over which epsilon anneals linearly
    num_envs: int = 8  # parallel episodes per run
    gamma: float | None = None  # None: the scenario's discount (capped at 0.99 unless horizon = "finite")
    # Inputs besides the belief, each known to the agent itself (core.learning.inputs.extra_inputs): "heard" (the
    # houses this step's message headers put the teammates it heard at), "clock" (the step).
    inputs: tuple[str, ...] = ()
    # "finite": no bootstrap from the horizon's last step (the objective sums to h); needs "clock".
    horizon: str = "infinite"
    target: str = "max"  # "max" (Eq. 5) or "double" (Double DQN)
    loss: str = "mse"  # "mse" (Eq. 5), "huber" (smooth L1, beta 1) or "hysteretic" (below)
    # "hysteretic" only: the weight of a squared TD error whose target lies BELOW the current Q (1 above):
    # hysteretic Q-learning (Matignon et al. 2007; Omidshafiei et al. 2017's DQN form), which keeps an
    # independent learner from unlearning a good action because a teammate explored when it took it.
    hysteretic_beta: float = 0.2
    # Steps of reward in each TD target: n_step m stores (x_t, a_t, r_t + γ r_{t+1} + ... + γ^(m-1) r_{t+m-1},
    # x_{t+m}) and bootstraps with γ^m (shorter at the horizon's end). 1 is Eq. 4-5. An uncorrected n-step
    # return (Rainbow's): a reward that arrives steps after the action that earned it (sensing first, acting
    # later) reaches that action's value without waiting for m bootstraps to carry it back.
    n_step: int = 1
    # "linear": Adam's step size lr x (1 - the share of the episodes done), to near 0 at the end (CleanRL's
    # anneal_lr): the greedy policy read at the last episode is then a settled network, not one snapshot of
    # a TD learner still moving with every minibatch.
    lr_schedule: str = "constant"
    # "paper": independent learners (Algorithm 1). "vdn": centralised training, the loss on the sum of
    # the run's agents' Q against the mean of their rewards (VDN). "guided": each agent's Q also
    # regressed, in training only, toward the exact potential's Q-values of its houses at the true state
    # (core/learning/algorithms/guided.py). "qmix": centralised training through a monotonic mixer per run
    # on the true state (algorithms/qmix.py). "guided_qmix": guided's guidance phase, then qmix's TD phase
    # (algorithms/guided_qmix.py). Execution is decentralised in all: each agent on its own network.
    algorithm: str = "paper"
    # guided and guided_qmix (the guide_* fields and eps_restart): the first guide_fraction of the episodes
    # train on the guidance loss alone; the rest on the TD loss of the training reward (guided_qmix: QMIX's),
    # plus guide_anchor times the guidance loss.
    guide_fraction: float = 0.5  # the best of 0.2-0.8 on the tuning set (docs/model.md)
    guide_anchor: float = 0.0
    # guided only: epsilon at the start of the TD phase, annealed linearly back to eps_end over eps_fraction
    # of the TD phase's episodes (the guidance leaves a greedy policy near the planner's, which never values
    # looking; the TD phase needs exploration to find what the training reward pays beyond it). 0: epsilon
    # follows the paper's schedule throughout.
    eps_restart: float = 0.0
    # guided only: the target of each agent's Q. "state": the potential's values at the TRUE state (the
    # regression learns their mean given what the agent knows); "belief": their mean over guide_samples
    # states drawn from the agent's own belief (the planner's values, estimated; core/learning/algorithms/guided.py).
    guide_target: str = "state"
    guide_samples: int = 16
    # guided only: "all": the squared error of every house's Q against its target; "centered": of the
    # differences between houses only (each side minus its mean over the houses), which is all the argmax
    # reads, so the TD phase can move the values' level to the training reward's scale without the guidance
    # holding it at the potential's.
    guide_loss: str = "all"
    # qmix and guided_qmix: the mixing network's width (pymarl's default 32).
    mixer_embed: int = 32

    def validate(self, prefix: str = "learner") -> LearnerParams:
        hidden = self.hidden
        if not isinstance(hidden, list | tuple) or not 1 <= len(hidden) <= 4:
            raise SpecError(f"{prefix}.hidden", "must list 1..4 layer sizes")
        hidden = tuple(_int(f"{prefix}.hidden[{i}]", h, 1, 1024) for i, h in enumerate(hidden))
        return LearnerParams(
            hidden=hidden,
            lr=_float(f"{prefix}.lr", self.lr, 0.0, 1.0, lo_open=True),
            batch_size=_int(f"{prefix}.batch_size", self.batch_size, 1, 4096),
            buffer_size=_int(f"{prefix}.buffer_size", self.buffer_size, 1, 1_000_000),
            learning_starts=_int(f"{prefix}.learning_starts", self.learning_starts, 0, 1_000_000),
            train_every=_int(f"{prefix}.train_every", self.train_every, 1, 1000),
            updates_per_step=_int(f"{prefix}.updates_per_step", self.updates_per_step, 1, 16),
            target_every=_int(f"{prefix}.target_every", self.target_every, 1, 1_000_000),
            eps_start=_float(f"{prefix}.eps_start", self.eps_start, 0.0, 1.0),
            eps_end=_float(f"{prefix}.eps_end", self.eps_end, 0.0, 1.0),
            eps_fraction=_float(f"{prefix}.eps_fraction", self.eps_fraction, 0.0, 1.0),
            num_envs=_int(f"{prefix}.num_envs", self.num_envs, 1, 1024),
            gamma=None if self.gamma is None else _float(f"{prefix}.gamma", self.gamma, 0.0, 1.0),
            inputs=self._inputs(prefix),
            horizon=_choice(f"{prefix}.horizon", self.horizon, HORIZONS),
            target=_choice(f"{prefix}.target", self.target, TARGETS),
            loss=_choice(f"{prefix}.loss", self.loss, LOSSES),
            hysteretic_beta=_float(f"{prefix}.hysteretic_beta", self.hysteretic_beta, 0.0, 1.0),
            n_step=_int(f"{prefix}.n_step", self.n_step, 1, 50),
            lr_schedule=_choice(f"{prefix}.lr_schedule", self.lr_schedule, LR_SCHEDULES),
            algorithm=_choice(f"{prefix}.algorithm", self.algorithm, ALGORITHMS),
            guide_fraction=_float(f"{prefix}.guide_fraction", self.guide_fraction, 0.0, 1.0),
            guide_anchor=_float(f"{prefix}.guide_anchor", self.guide_anchor, 0.0, 1000.0),
            eps_restart=_float(f"{prefix}.eps_restart", self.eps_restart, 0.0, 1.0),
            guide_target=_choice(f"{prefix}.guide_target", self.guide_target, GUIDE_TARGETS),
            guide_samples=_int(f"{prefix}.guide_samples", self.guide_samples, 1, 1024),
            guide_loss=_choice(f"{prefix}.guide_loss", self.guide_loss, GUIDE_LOSSES),
            mixer_embed=_int(f"{prefix}.mixer_embed", self.mixer_embed, 1, 1024),
        ).check(prefix)

    def _inputs(self, prefix: str) -> tuple[str, ...]:
        if not isinstance(self.inputs, list | tuple):
            raise SpecError(f"{prefix}.inputs", f"must list some of {', '.join(agent_inputs.INPUTS)}")
        chosen = {_choice(f"{prefix}.inputs[{i}]", x, agent_inputs.INPUTS) for i, x in enumerate(self.inputs)}
        return tuple(x for x in agent_inputs.INPUTS if x in chosen)  # canonical order, no repeats

    def check(self, prefix: str) -> LearnerParams:
        if self.horizon == "finite" and "clock" not in self.inputs:
            raise SpecError(f"{prefix}.horizon", "\"finite\" needs \"clock\" in inputs (the value depends on the step)")
        return self

    @property
    def first_update_at(self) -> int:
        """The replay memory's size (transitions per agent) from which updates are due: learning_starts, and
        never an empty memory (learning_starts 0 with n_step > 1 stores nothing at first)."""
        return max(self.learning_starts, 1)

    def discount(self, scenario: ScenarioSpec) -> float:
        # Without a horizon the target always bootstraps, so an undiscounted one would never settle.
        if self.gamma is not None:
            return self.gamma
        return scenario.discount if self.horizon == "finite" else min(scenario.discount, 0.99)

    def input_dim(self, scenario: ScenarioSpec, n: int) -> int:
        extra = {"heard": (n - 1) * scenario.houses, "clock": scenario.horizon}
        return scenario.houses * scenario.demands * scenario.levels + sum(extra[x] for x in self.inputs)


# The named learners. "paper" is Algorithm 1 as docs/model.md's table gives it; "guided" the best
# potential-guided candidate on the tuning set (docs/model.md, "A learner that reaches the planner"), which
# met issue 22's criterion on three teams of four; "qmix" QMIX with the paper's settings; "guided_qmix" the
# guidance then QMIX with the guided learner's settings, the candidate measured in docs/model.md ("Guidance,
# then QMIX").
LEARNERS: dict[str, LearnerParams] = {
    "paper": LearnerParams(),
    "vdn": LearnerParams(algorithm="vdn"),
    "guided": LearnerParams(algorithm="guided", inputs=("clock",), horizon="finite"),
    "qmix": LearnerParams(algorithm="qmix"),
    "guided_qmix": LearnerParams(algorithm="guided_qmix", inputs=("clock",), horizon="finite"),
}
DEFAULT_LEARNER = "guided_qmix"  # issue 22's criterion chose it (docs/model.md, "Guidance, then QMIX")
# CPU per training episode relative to the paper learner (`htlab bench`'s learners section, bench/learner_cost.py:
# fig4-nh1, three runs stacked, 400 episodes, one torch thread; measured 2026-12-24 at a1238e9, beside other
# work, every learner alike; docs/performance.md). The composer's time estimate scales by it.
LEARNER_COSTS: dict[str, float] = {"paper": 1.0, "vdn": 0.98, "guided": 1.38, "qmix": 1.63, "guided_qmix": 1.68}
assert set(LEARNER_COSTS) == set(LEARNERS)
# One line each, for the composer's choice and GET /api/presets.
LEARNER_DESCRIPTIONS: dict[str, str] = {
    "paper": "the paper's Algorithm 1: independent DQN on each agent's own belief",
    "vdn": "centralised training on the sum of the team's Q (VDN); each agent acts alone",
    "guided": "each agent's Q first regressed on the exact potential's values (training only), then TD on "
              "its own training reward; each agent acts alone",
    "qmix": "centralised training through a monotonic mixer of the team's Q on the true state (QMIX); each "
            "agent acts alone",
    "guided_qmix": "each agent's Q first regressed on the exact potential's values (training only), then QMIX's "
                   "TD on the team's training reward; each agent acts alone",
}
assert set(LEARNER_DESCRIPTIONS) == set(LEARNERS)


def default_learner() -> LearnerParams:
    return LEARNERS[DEFAULT_LEARNER]


def learner_from_dict(data: Any, prefix: str = "learner") -> LearnerParams:
    """A learner from a name or a dict (fields over the named learner of its algorithm)."""
    if isinstance(data, str):
        data = {"algorithm": data}
    if not isinstance(data, dict):
        raise SpecError(prefix, f"must be a learner's name ({', '.join(ALGORITHMS)}) or an object of its fields")
    data = dict(data)
    if "mixer" in data and "algorithm" not in data:  # configs stored before the learners had names
        mixer = data.pop("mixer")
        if mixer not in ("none", "vdn"):
            raise SpecError(f"{prefix}.mixer", f"replaced by {prefix}.algorithm (one of {', '.join(ALGORITHMS)})")
        data["algorithm"] = "vdn" if mixer == "vdn" else "paper"
    name = _choice(f"{prefix}.algorithm", data.get("algorithm", DEFAULT_LEARNER), ALGORITHMS)
    return _from_dict(LearnerParams, {**to_dict(LEARNERS[name]), **data}, prefix).validate(prefix)


@dataclass(frozen=True)
class TrainConfig:
    scenario: ScenarioSpec
    team: TeamSpec
    episodes: int = 500
    seed: int = 0
    reward: str = "belief"  # training reward: each agent's belief reward, or the system reward
    learner: LearnerParams = field(default_factory=default_learner)
    preset: str = ""

    def validate(self, prefix: str = "config") -> TrainConfig:
        sc = self.scenario if isinstance(self.scenario, ScenarioSpec) else scenario_from_dict(
            self.scenario, f"{prefix}.scenario")
        tm = self.team if isinstance(self.team, TeamSpec) else team_from_dict(self.team, f"{prefix}.team")
        lp = self.learner if isinstance(self.learner, LearnerParams) else learner_from_dict(
            self.learner, f"{prefix}.learner")
        if self.reward not in REWARDS:
            raise SpecError(f"{prefix}.reward", f"must be one of {', '.join(REWARDS)}, got {self.reward!r}")
        return TrainConfig(
            scenario=sc.validate(f"{prefix}.scenario"),
            team=tm.validate(f"{prefix}.team"),
            episodes=_int(f"{prefix}.episodes", self.episodes, 1, 1_000_000),
            seed=_int(f"{prefix}.seed", self.seed, 0, 2**63 - 1),
            reward=self.reward,
            learner=lp.validate(f"{prefix}.learner"),
            preset=str(self.preset),
        )

    @property
    def rounds(self) -> int:
        return math.ceil(self.episodes / self.learner.num_envs)

    @property
    def gradient_updates(self) -> int:
        """The gradient updates training makes (the Trainer's `updates` at the end), known before it starts:
        updates_per_step every train_every steps from the step at which the replay memory first holds
        learning_starts transitions per agent. A round stores num_envs transitions a step once its n_step
        window is full (from step n_step) and the window's rest at its last step. 0: never trained."""
        lp, h = self.learner, self.scenario.horizon
        starts = lp.first_update_at
        steps, need = self.rounds * h, math.ceil(starts / lp.num_envs)  # stores of num_envs transitions each
        if lp.buffer_size < starts or need > steps:
            return 0
        r = (need - 1) // h  # the round in which the memory reaches it, with k of that round's h stores
        k = need - r * h
        first = r * h + min(k + lp.n_step - 1, h)
        return (steps // lp.train_every - (first - 1) // lp.train_every) * lp.updates_per_step

    def untrained(self) -> str | None:
        """Why training would leave the networks at their initial weights, in one line; None if it updates."""
        if self.gradient_updates:
            return None
        lp = self.learner
        stored = min(self.rounds * self.scenario.horizon * lp.num_envs, lp.buffer_size)
        if stored >= lp.first_update_at:  # the memory fills, but no step that is a multiple of train_every follows
            return (f"learner.train_every {lp.train_every} is more than the steps left once the memory holds "
                    f"learner.learning_starts {lp.learning_starts} transitions per agent, in {self.episodes} "
                    f"episodes of horizon {self.scenario.horizon}: no gradient update, the networks keep their "
                    "initial weights (train more episodes or lower learner.train_every)")
        return (f"learner.learning_starts {lp.learning_starts} is more than the {stored} transitions per agent "
                f"that {self.episodes} episodes of horizon {self.scenario.horizon} store: no gradient update, "
                "the networks keep their initial weights (train more episodes or lower learner.learning_starts)")

    def to_dict(self) -> dict:
        return to_dict(self)


def config_from_dict(data: Any, prefix: str = "config") -> TrainConfig:
    return _from_dict(TrainConfig, data, prefix).validate(prefix)


def stack_key(c: TrainConfig) -> tuple:
    """Runs can share one Trainer when everything but seed, team values and reward agrees."""
    return (c.scenario, c.team.n, c.learner, c.rounds)


def epsilon_at(lp: LearnerParams, episode: int, episodes: int) -> float:
    span = max(1.0, lp.eps_fraction * episodes)
    frac = min(1.0, episode / span)
    return lp.eps_start + frac * (lp.eps_end - lp.eps_start)


def replace_config(cfg: TrainConfig, **changes) -> TrainConfig:
    return dataclasses.replace(cfg, **changes).validate()
