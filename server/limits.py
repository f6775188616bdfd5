"""Work and memory bounds per request, so no request can make the machine work for days
or allocate more than it has. Violations raise `SpecError` naming the field to change."""

from __future__ import annotations

from core.evaluation import EvalConfig
from core.learner import TrainConfig
from core.specs import ScenarioSpec, SpecError

MAX_ENV_STEPS_PER_RUN = 5_000_000  # episodes x horizon
MAX_JOB_EPISODES = 2_000_000  # summed over the runs of a job
MAX_REPLAY_BYTES = 1 << 30  # replay memory of one run
MAX_EVAL_CELLS = 250_000_000  # trials x teams x agents x houses x demands x levels in one evaluation call
GiB = float(1 << 30)


def check_config(cfg: TrainConfig, prefix: str = "") -> None:
    p = f"{prefix}." if prefix else ""
    steps = cfg.episodes * cfg.scenario.horizon
    if steps > MAX_ENV_STEPS_PER_RUN:
        raise SpecError(f"{p}episodes", f"episodes x horizon must be at most {MAX_ENV_STEPS_PER_RUN}, got "
                                        f"{cfg.episodes} x {cfg.scenario.horizon}")
    obs = cfg.scenario.houses * cfg.scenario.demands * cfg.scenario.levels
    replay = cfg.team.n * cfg.learner.buffer_size * (2 * obs * 4 + 8 + 4)
    if replay > MAX_REPLAY_BYTES:
        raise SpecError(f"{p}config.learner.buffer_size",
                        f"replay memory would need {replay / GiB:.1f} GiB (agents x buffer_size x belief size); "
                        f"at most 1 GiB, lower buffer_size")


def check_episodes(total: int, field: str = "configs") -> None:
    if total > MAX_JOB_EPISODES:
        raise SpecError(field, f"the job's runs total {total} episodes; at most {MAX_JOB_EPISODES}")


def check_eval(ec: EvalConfig, scenario: ScenarioSpec, n_agents: int, teams: int = 1, field: str = "trials") -> None:
    cells = ec.trials * teams * n_agents * scenario.houses * scenario.demands * scenario.levels
    if cells > MAX_EVAL_CELLS:
        most = MAX_EVAL_CELLS // max(1, teams * n_agents * scenario.houses * scenario.demands * scenario.levels)
        raise SpecError(field, f"must be at most {most} for {teams} team(s) of {n_agents} agents on "
                               f"{scenario.houses} houses, got {ec.trials}")
