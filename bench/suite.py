"""The measurements of `htlab bench`, each taken side by side in this one process.

rollout     agent-steps per second of the batched env (reset + steps, beliefs updated), against
            the loop reference (core.model.reference.ReferenceEnv) and the PettingZoo adapter stepped
            in a plain Python loop with random actions.
training    environment transitions per second of the batched learner against the per-agent
            DQN baseline (bench.baseline_dqn), and the wall time each needs to reach the same
            evaluation score on the small `disaster-relief` preset.
evaluation  seconds for 2000 evaluation trials of a trained 3-agent team.
sweep       wall time to train 4 teams stacked in one Trainer against 4 separate Trainers.
potential   seconds and peak memory of the exact optimum (core.potential.exact.solve) by scenario size,
            each in a fresh child process so its peak memory is its own.

Rates are per second of wall time; ratios are htlab / other (for the sweep separate / stacked).
Every size lives in `Sizes`, so the test can run the whole suite tiny.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import torch

from core.evaluation.evaluate import EvalConfig, evaluate_baselines, evaluate_nets
from core.learning.config import LearnerParams, TrainConfig
from core.learning.learner import make_trainer
from core.learning.trainer import Trainer
from core.model import env, rng
from core.model.pettingzoo_env import HTParallelEnv
from core.model.reference import ReferenceEnv
from core.spec import presets

from .baseline_dqn import BaselineDQN

# The bench's scenario: disaster-relief with 8 regular houses (the 8 houses of `disaster-relief-aux`,
# none auxiliary), 4 agents. The time-to-score race runs on the small preset `disaster-relief`.
SCENARIO = dataclasses.replace(presets.DISASTER_RELIEF_AUX, auxiliary=0, name="disaster-relief-8").validate()
TEAM = presets.uniform_team(4)
SWEEP_TEAMS = [
    presets.uniform_team(4),
    presets.uniform_team(4, fire=3, rescue=1),
    presets.uniform_team(4, fire=1, rescue=3, sensing=3),
    presets.uniform_team(4, fire=2, rescue=2, comm=4, theta=5.0),
]


@dataclass(frozen=True)
class Sizes:
    rollout_batch: int = 2048  # episodes stepped together by the batched env
    rollout_reps: int = 5  # timed batches of full episodes (median)
    loop_seconds: float = 4.0  # how long each plain loop (reference, PettingZoo) runs
    learner_envs: int = 32  # parallel episodes of the batched learner for throughput (LearnerParams.num_envs)
    race_envs: int = 8  # parallel episodes of the batched learner in the time-to-score race
    throughput_rounds: int = 6  # timed rounds of the batched learner
    baseline_steps: int = 600  # timed baseline steps
    race_steps: int = 15_000  # baseline environment steps in the time-to-score race
    race_checks: int = 12  # evaluations of the baseline along the way (the batched learner: as often, by episodes)
    race_trials: int = 1000  # evaluation trials per check
    race_max_factor: float = 3.0  # the batched learner may use up to this many times the baseline's episodes
    eval_trials: int = 2000  # the figure is for 2000; only the test's tiny run uses fewer
    eval_reps: int = 5
    sweep_episodes: int = 160
    learning_starts: int = 1000
    potential: tuple[tuple[int, int], ...] = ((3, 3), (4, 3), (3, 4))  # (houses, agents) solved exactly
    learner_cost_episodes: int = 400  # per run, 3 runs stacked, every named learner


FULL = Sizes()
QUICK = Sizes(rollout_batch=1024, rollout_reps=3, loop_seconds=2.0, throughput_rounds=3, baseline_steps=300,
              race_steps=4500, race_checks=8, race_trials=500, eval_reps=3, sweep_episodes=64, learning_starts=500)
TINY = Sizes(rollout_batch=8, rollout_reps=1, loop_seconds=0.05, learner_envs=4, race_envs=4, throughput_rounds=1,
             baseline_steps=10, race_steps=120, race_checks=2, race_trials=8, race_max_factor=1.0, eval_trials=16,
             eval_reps=1,
             sweep_episodes=4, learning_starts=16, potential=((2, 2),), learner_cost_episodes=16)
SIZES = {"full": FULL, "quick": QUICK, "tiny": TINY}


def machine() -> dict:
    info = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
    }
    try:
        from threadpoolctl import threadpool_info

        info["blas_threads"] = {p.get("internal_api", "?"): p.get("num_threads") for p in threadpool_info()}
    except ImportError:
        info["blas_threads"] = {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
                                if os.environ.get(k)} or "default (threadpoolctl not installed)"
    return info


def _median_time(fn: Callable[[], object], reps: int) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


# ---------------------------------------------------------------- rollout

def rollout_batched(B: int, reps: int, threads: int = 1, scenario=None, team=None) -> float:
    """Agent-steps/s: B full episodes (reset + horizon steps) with random actions, median of reps.
    With threads > 1 the batch is split into that many batches stepped in as many Python threads
    (numpy and torch release the GIL in their array work); torch itself runs one thread each."""
    scenario, team = scenario or SCENARIO, team or TEAM
    h, n, p = scenario.horizon, team.n, scenario.houses
    parts = [B // threads + (1 if i < B % threads else 0) for i in range(threads)]
    params = [env.make_params(scenario, team, b) for b in parts]
    actions = [np.random.default_rng(i).integers(0, p, (h, b, n)) for i, b in enumerate(parts)]
    episode = [0]

    def part(i: int) -> None:
        state = env.reset(rng.seed_keys(episode[0], np.arange(parts[i]) + sum(parts[:i])), params[i])
        for t in range(h):
            state, _ = env.step(state, actions[i][t], params[i])

    if threads == 1:
        def run():
            part(0)
            episode[0] += 1
        run()  # warm-up: table caches, allocator
        return B * n * h / _median_time(run, reps)
    torch_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with ThreadPoolExecutor(threads) as pool:
            def run():
                list(pool.map(part, range(threads)))
                episode[0] += 1
            run()
            return B * n * h / _median_time(run, reps)
    finally:
        torch.set_num_threads(torch_threads)


def _loop_rate(step_episode: Callable[[int], int], seconds: float) -> float:
    """Agent-steps/s of a plain loop that plays whole episodes until `seconds` have passed."""
    done, ep = 0, 0
    t0 = time.perf_counter()
    while True:
        done += step_episode(ep)
        ep += 1
        if time.perf_counter() - t0 >= seconds:
            break
    return done / (time.perf_counter() - t0)


def rollout_reference(seconds: float) -> float:
    ref = ReferenceEnv(SCENARIO, TEAM)
    r = np.random.default_rng(0)

    def episode(ep: int) -> int:
        ref.reset(seed=ep)
        for _ in range(SCENARIO.horizon):
            ref.step(r.integers(0, SCENARIO.houses, TEAM.n))
        return SCENARIO.horizon * TEAM.n

    return _loop_rate(episode, seconds)


def rollout_pettingzoo(seconds: float) -> float:
    pz = HTParallelEnv(SCENARIO, TEAM, seed=0)
    pz.reset(seed=0)
    for a in pz.possible_agents:
        pz.action_space(a).seed(0)

    def episode(ep: int) -> int:
        pz.reset()
        steps = 0
        while pz.agents:
            pz.step({a: pz.action_space(a).sample() for a in pz.agents})
            steps += len(pz.possible_agents)
        return steps

    return _loop_rate(episode, seconds)


def rollout(sz: Sizes, threads: int = 1) -> dict:
    batched = rollout_batched(sz.rollout_batch, sz.rollout_reps, threads)
    reference = rollout_reference(sz.loop_seconds)
    pettingzoo = rollout_pettingzoo(sz.loop_seconds)
    return {"batched": batched, "reference": reference, "pettingzoo": pettingzoo,
            "ratio_reference": batched / reference, "ratio_pettingzoo": batched / pettingzoo,
            "batch": sz.rollout_batch, "threads": threads, "scenario": SCENARIO.name, "agents": TEAM.n}


# ---------------------------------------------------------------- training

# Hyperparameters. The baseline keeps the learner's defaults (minibatch 64, Adam 3e-4: tuned for one
# update per environment step, and better for it on this bench than the batched learner's settings).
# The batched learner updates once per step of all its parallel episodes (8 transitions per agent per
# update in the race), so it takes a 2x larger minibatch, a 3x larger step and copies its target
# network every 25 updates instead of 100 (128, 1e-3, 25); everything else is the same
# (docs/performance.md: the baseline learned no faster with these).
BATCHED = {"batch_size": 128, "lr": 1e-3, "target_every": 25}


def learner_params(sz: Sizes, num_envs: int, batched: bool = True) -> LearnerParams:
    """The bench's hyperparameters with the number of parallel episodes and (small benches) a shorter warm-up."""
    extra = BATCHED if batched else {}
    return LearnerParams(num_envs=num_envs, learning_starts=sz.learning_starts, **extra).validate()


def throughput_batched(sz: Sizes) -> float:
    """Env transitions/s of the batched learner once it updates every step (memory past learning_starts)."""
    lp = learner_params(sz, sz.learner_envs)
    h = SCENARIO.horizon
    rounds_warm = -(-sz.learning_starts // (lp.num_envs * h)) + 1
    cfg = TrainConfig(SCENARIO, TEAM, episodes=lp.num_envs * (rounds_warm + sz.throughput_rounds), learner=lp)
    tr = make_trainer([cfg.validate()])
    for _ in range(rounds_warm):
        tr.run_round()
    t0 = time.perf_counter()
    for _ in range(sz.throughput_rounds):
        tr.run_round()
    return sz.throughput_rounds * lp.num_envs * h / (time.perf_counter() - t0)


def throughput_baseline(sz: Sizes) -> float:
    lp = learner_params(sz, 1, batched=False)
    base = BaselineDQN(SCENARIO, TEAM, lp, total_steps=10 * sz.learning_starts)
    base.train(sz.learning_starts + 1)
    return sz.baseline_steps / base.train(sz.baseline_steps)


def _eval_result(net, scenario, team, trials: int):
    return evaluate_nets(net, [team], scenario, EvalConfig(trials=trials, baselines=()))[0]


def _eval_score(net, scenario, team, trials: int) -> float:
    return float(_eval_result(net, scenario, team, trials).score.mean())


def time_to_score(sz: Sizes) -> dict:
    """The baseline trains `race_steps` env steps; the target is its evaluation score then, taken as
    the lower end of that score's 95% confidence interval (a score the evaluation cannot tell apart
    from it). Both learners are evaluated at checkpoints on the same trials (evaluation time not
    counted) and the time each first reaches the target is taken: the baseline too is credited
    with the first checkpoint at which it got there, even if before its last."""
    pre = presets.get_preset("disaster-relief")
    sc, team, h = pre.scenario, pre.team, pre.scenario.horizon
    episodes = max(1, sz.race_steps // h)
    base_lp = learner_params(sz, 1, batched=False)
    base = BaselineDQN(sc, team, base_lp, total_steps=episodes * h, reward=pre.reward)
    every = max(h, (episodes // sz.race_checks) * h)
    checks: list[tuple[float, float, int]] = []  # (training seconds so far, score, steps)
    clock = [0.0]
    t_start = [time.perf_counter()]

    def check(b: BaselineDQN) -> None:
        clock[0] += time.perf_counter() - t_start[0]
        checks.append((clock[0], _eval_score(b.stacked_net(), sc, team, sz.race_trials), b.steps))
        t_start[0] = time.perf_counter()

    t_start[0] = time.perf_counter()
    for _ in range(episodes * h):
        base.step()
        if base.steps % every == 0:
            check(base)
    if not checks or base.steps % every:
        check(base)
    final = _eval_result(base.stacked_net(), sc, team, sz.race_trials).summary()
    target = final["ci95"][0]
    base_time, base_steps = next(((t, n) for t, s, n in checks if s >= target), checks[-1][::2])

    lp = learner_params(sz, sz.race_envs)
    budget = max(lp.num_envs, int(episodes * sz.race_max_factor))
    cfg = TrainConfig(sc, team, episodes=budget, seed=0, reward=pre.reward, learner=lp).validate()
    tr = make_trainer([cfg])
    check_every = max(1, every // h // lp.num_envs)  # about as many episodes apart as the baseline's checks
    spent, reached, batched_score = 0.0, None, None
    while not tr.finished:
        t0 = time.perf_counter()
        tr.run_round()
        spent += time.perf_counter() - t0
        if tr.rounds_done % check_every == 0 or tr.finished:
            batched_score = _eval_score(tr.online, sc, team, sz.race_trials)
            if batched_score >= target:
                reached = spent
                break
    rand = evaluate_baselines(sc, team, EvalConfig(trials=sz.race_trials, baselines=("random",)))["random"]
    return {
        "preset": pre.name, "target_score": target, "baseline_score": final["mean"],
        "random_score": float(rand.score.mean()), "batched_envs": lp.num_envs,
        "baseline_steps": base.steps, "baseline_s": base_time, "baseline_reached_episodes": base_steps // h,
        "batched_episodes": tr.episodes_done, "batched_s": reached, "batched_final_score": batched_score,
        "ratio": (base_time / reached) if reached else None,
        "trainer": tr,
    }


def training(sz: Sizes) -> tuple[dict, Trainer]:
    batched = throughput_batched(sz)
    baseline = throughput_baseline(sz)
    race = time_to_score(sz)
    trainer = race.pop("trainer")
    return {"batched": batched, "baseline": baseline, "ratio": batched / baseline,
            "time_to_score_ratio": race["ratio"], "num_envs": sz.learner_envs, "time_to_score": race}, trainer


# ---------------------------------------------------------------- evaluation and sweep

def evaluation(sz: Sizes, trainer: Trainer) -> float:
    """Seconds for 2000 evaluation trials (the protocol of core.evaluation.evaluate) of a trained 3-agent team."""
    cfg = trainer.configs[0]
    ec = EvalConfig(trials=sz.eval_trials, baselines=())
    evaluate_nets(trainer.online, [cfg.team], cfg.scenario, ec)  # warm-up
    return _median_time(lambda: evaluate_nets(trainer.online, [cfg.team], cfg.scenario, ec), sz.eval_reps)


def sweep(sz: Sizes) -> dict:
    """Train 4 teams (4 agents, 8 houses) stacked in one Trainer, and the same 4 in 4 Trainers."""
    lp = learner_params(sz, 8, batched=False)  # the learner's defaults: a sweep as a user would run it
    configs = [TrainConfig(SCENARIO, t, episodes=sz.sweep_episodes, seed=k, learner=lp).validate()
               for k, t in enumerate(SWEEP_TEAMS)]

    def train(cs):
        return make_trainer(cs).run()

    warm = [dataclasses.replace(c, episodes=lp.num_envs).validate() for c in configs]
    train(warm)  # warm-up: first calls of torch kernels and the env's table caches
    train(warm[:1])
    t0 = time.perf_counter()
    train(configs)
    stacked = time.perf_counter() - t0
    alone = []
    for c in configs:
        t0 = time.perf_counter()
        train([c])
        alone.append(time.perf_counter() - t0)
    separate = sum(alone)
    one = separate / len(alone)
    return {"stacked_s": stacked, "separate_s": separate, "ratio": separate / stacked,
            "one_s": one, "stacked_vs_one": stacked / one, "teams": len(configs), "episodes": sz.sweep_episodes}


# ---------------------------------------------------------------- the potential

POTENTIAL_CAPS = [(1, 1), (3, 2), (2, 3), (2, 1)]  # fig4-nh1's team (all capabilities distinct), a 4th agent


def potential_child(houses: int, agents: int) -> dict:
    """One exact solve of disaster-relief with `houses` houses and the first `agents` of POTENTIAL_CAPS,
    horizon 30: seconds, and the peak resident memory it added to this (fresh) process."""
    import resource

    from core.potential.exact import problem_for, solve
    from core.spec.specs import AgentSpec, TeamSpec

    sc = dataclasses.replace(presets.DISASTER_RELIEF, houses=houses).validate()
    team = TeamSpec(tuple(AgentSpec(fire=f, rescue=r) for f, r in POTENTIAL_CAPS[:agents])).validate()
    pb = problem_for(sc, team)
    _ = pb.leaves, pb.contractions
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    sol = solve(pb)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before  # KiB on Linux
    return {"houses": houses, "agents": agents, "states": pb.states, "joint_actions": len(pb.joint),
            "leaves": len(pb.leaves[1]), "contractions_per_step": pb.contractions, "horizon": sc.horizon,
            "seconds": sol.seconds, "cpu_seconds": sol.cpu_seconds, "peak_mib": peak / 1024, "value": sol.value()}


def potential(sz: Sizes) -> dict:
    """{"<h>h_<n>a": potential_child(h, n)} for every size, each in its own process."""
    import json
    import subprocess
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])
    envv = {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = {}
    for h, n in sz.potential:
        code = f"import json; from bench.suite import potential_child; print(json.dumps(potential_child({h}, {n})))"
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=envv)
        out[f"{h}h_{n}a"] = json.loads(r.stdout.strip().splitlines()[-1])
    return out
