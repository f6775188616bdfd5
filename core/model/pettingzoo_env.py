"""A PettingZoo `ParallelEnv` over one episode of the batched environment (B = 1).

Observation: the agent's own belief, flattened ([p * D * L] float32 in [0, 1]).
Rendering: `render_mode="ansi"` gives the replay view's picture as text (core.model.render.ansi_frame).
Action: the house it goes to, Discrete(p). Reward: the agent's belief reward
(Eq. 6), or the system reward for every agent with reward="system". Episodes
are never terminated early; every agent is truncated at the horizon.
`infos[agent]` carries the system reward, the step and the completion step.

Seeding: `reset(seed=s)` starts episode 0 of seed s, whose key is
`core.model.rng.seed_keys(s, 1)[0]` (the key the trainer gives a run's first
episode); `reset()` without a seed moves on to the next episode of the same seed.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from core.model import env as E
from core.model import rng
from core.model.render import ansi_frame
from core.spec.specs import ScenarioSpec, TeamSpec

REWARD_MODES = ("belief", "system")


class HTParallelEnv(ParallelEnv):
    metadata = {"name": "htlab_ht_decpomdp_v0", "render_modes": ["ansi"], "is_parallelizable": True}

    def __init__(self, scenario: ScenarioSpec, team: TeamSpec, reward: str = "belief", seed: int | None = None,
                 evaluation: bool = False, render_mode: str | None = None):
        if reward not in REWARD_MODES:
            raise ValueError(f"reward: must be one of {', '.join(REWARD_MODES)}, got {reward!r}")
        self.scenario = scenario.validate()
        self.team = team.validate()
        self.reward_mode = reward
        self.evaluation = evaluation
        self.params = E.make_params(self.scenario, self.team, 1, evaluation=evaluation)
        names = [a.name for a in self.team.agents]
        if all(names) and len(set(names)) == len(names):
            self.possible_agents = names
        else:
            self.possible_agents = [f"agent_{i}" for i in range(self.team.n)]
        self.agents: list[str] = []
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: must be None or 'ansi', got {render_mode!r}")
        self.render_mode = render_mode
        self._last_reward: float | None = None  # the last step's system reward, for render()
        s = self.scenario
        dim = s.houses * s.demands * s.levels
        self._obs_space = spaces.Box(0.0, 1.0, shape=(dim,), dtype=np.float32)
        self._act_space = spaces.Discrete(s.houses)
        self._seed = int(np.random.SeedSequence().entropy) & 0xFFFFFFFFFFFFFFFF if seed is None else int(seed)
        self._episode = -1
        self._state: E.EnvState | None = None

    # One space object shared by every agent: PettingZoo requires the same object on every call.
    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    def _observations(self) -> dict[str, np.ndarray]:
        vec = self._state.belief[0].reshape(self.team.n, -1).astype(np.float32)
        return {a: np.clip(vec[i], 0.0, 1.0) for i, a in enumerate(self.possible_agents)}

    def _info(self, system_reward: float | None) -> dict:
        st = self._state
        return {"system_reward": system_reward, "t": st.t, "completion": int(st.completion[0])}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._seed, self._episode = int(seed), 0
        else:
            self._episode += 1
        keys = rng.seed_keys(self._seed, np.array([self._episode]))
        self._state = E.reset(keys, self.params)
        self.agents = list(self.possible_agents)
        self._last_reward = None
        info = self._info(None)
        return self._observations(), {a: dict(info) for a in self.agents}

    def step(self, actions: dict):
        if self._state is None or not self.agents:
            raise RuntimeError("step: call reset() first (the episode is over)")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions: missing for {', '.join(missing)}")
        act = np.array([[int(actions[a]) for a in self.possible_agents]], dtype=np.int64)
        self._state, info = E.step(self._state, act, self.params)
        system = float(info.system_reward[0])
        self._last_reward = system
        if self.reward_mode == "system":
            rewards = {a: system for a in self.agents}
        else:
            rewards = {a: float(info.belief_reward[0, i]) for i, a in enumerate(self.possible_agents)}
        done = self._state.t >= self.scenario.horizon
        terminations = {a: False for a in self.agents}
        truncations = {a: done for a in self.agents}
        obs = self._observations()
        base = self._info(system)
        infos = {a: {**base, "belief_reward": float(info.belief_reward[0, i])}
                 for i, a in enumerate(self.possible_agents)}
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The true demand levels [p * D] (for centralised critics; agents never see it)."""
        if self._state is None:
            raise RuntimeError("state: call reset() first")
        return self._state.levels[0].reshape(-1).copy()

    def render(self) -> str | None:
        """render_mode="ansi": the houses' true levels, who is where, and each agent's belief, as text
        (the replay view's picture, core.model.render.ansi_frame)."""
        if self.render_mode is None:
            return None
        st = self._state
        if st is None:
            raise RuntimeError("render: call reset() first")
        frame = {"t": st.t, "levels": st.levels[0].tolist(), "beliefs": st.belief[0],
                 "positions": None if st.actions is None else st.actions[0].tolist(),
                 "rewards": None if self._last_reward is None else {"system": self._last_reward},
                 "complete": bool(st.completion[0] >= 0)}
        s = self.scenario
        return ansi_frame(frame, s.houses, s.demands, self.team.n)

    def close(self):
        pass
