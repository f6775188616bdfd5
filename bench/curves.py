"""The curves of `htlab bench`: the stacking curve and the scaling table.

stacking  1 / 4 / 16 / 64 teams of 4 agents (8 houses) stacked in one Trainer: seconds per training
          round once every network updates (median of the timed rounds), the cost per team, the
          ratio to one team alone, and memory. Each count runs in a fresh child process, so its
          peak resident memory is its own.
scaling   by houses x agents: rollout agent-steps/s of the batched env (random actions, whole
          episodes) and training transitions/s of one team's Trainer once it updates every step.
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

from core.learning.config import TrainConfig
from core.learning.learner import make_trainer
from core.learning.trainer import Trainer
from core.spec import presets

from . import suite


def _round_times(tr: Trainer, warm: int, timed: int) -> list[float]:
    for _ in range(warm):
        tr.run_round()
    times = []
    for _ in range(timed):
        t0 = time.perf_counter()
        tr.run_round()
        times.append(time.perf_counter() - t0)
    return times


def _learner(envs: int):
    # The learner's defaults (a sweep as a user would run it), with the first update after one round:
    # how full the memory is does not change an update's cost, only the warm-up's length.
    lp = suite.learner_params(suite.QUICK, envs, batched=False)
    return dataclasses.replace(lp, learning_starts=envs * suite.SCENARIO.horizon).validate()


def stack_child(teams: int, rounds: int, envs: int = 8) -> dict:
    """`teams` teams (suite.SWEEP_TEAMS in turn, seeds 0..) stacked in one Trainer on the bench's
    scenario: per-round seconds after a warm-up round with updates, and the memory this added."""
    import resource

    torch.set_num_threads(1)
    lp = _learner(envs)
    h = suite.SCENARIO.horizon
    configs = [TrainConfig(suite.SCENARIO, suite.SWEEP_TEAMS[k % len(suite.SWEEP_TEAMS)],
                           episodes=envs * (rounds + 2), seed=k, learner=lp).validate() for k in range(teams)]
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tr = make_trainer(configs)
    times = _round_times(tr, 2, rounds)  # round 1 fills the memory, round 2 warms the update's kernels
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before  # KiB on Linux
    tensors = [tr.memory.buf, *tr.online.parameters(),
               *tr.target.parameters()] + [v for st in tr.opt.state.values() for v in st.values()]
    allocated = sum(t.numel() * t.element_size() for t in tensors)
    return {"teams": teams, "networks": tr.G, "envs_per_team": envs, "rounds": rounds,
            "round_s": statistics.median(times), "round_s_all": times,
            "transitions_per_round": teams * envs * h,
            "peak_rss_mib": peak / 1024, "allocated_mib": allocated / 2**20}


def _child(code: str) -> dict:
    root = str(Path(__file__).resolve().parents[1])
    envv = {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=envv)
    return json.loads(r.stdout.strip().splitlines()[-1])


def stacking(counts: tuple[int, ...], rounds: int, envs: int = 8) -> dict:
    """{"points": [...]} one per team count; per_team_s = round_s / teams, vs_one = round_s / one team's."""
    points = [_child(f"import json; from bench.curves import stack_child; "
                     f"print(json.dumps(stack_child({t}, {rounds}, {envs})))") for t in counts]
    one = next((p["round_s"] for p in points if p["teams"] == 1), None)
    for p in points:
        p["per_team_s"] = p["round_s"] / p["teams"]
        p["vs_one"] = p["round_s"] / one if one else None
    return {"scenario": suite.SCENARIO.name, "agents": suite.TEAM.n, "points": points}


def scaling(houses: tuple[int, ...], agents: tuple[int, ...], batch: int, reps: int, rounds: int) -> dict:
    """One cell per (houses, agents): rollout agent-steps/s (median of reps) and training transitions/s
    of one team (median round after a warm-up round with updates)."""
    cells = []
    for p in houses:
        sc = dataclasses.replace(suite.SCENARIO, houses=p, name=f"disaster-relief-{p}").validate()
        for n in agents:
            team = presets.uniform_team(n)
            rollout = suite.rollout_batched(batch, reps, scenario=sc, team=team)
            lp = _learner(8)
            cfg = TrainConfig(sc, team, episodes=8 * (rounds + 2), learner=lp).validate()
            rt = statistics.median(_round_times(make_trainer([cfg]), 2, rounds))
            cells.append({"houses": p, "agents": n, "rollout": rollout, "training": 8 * sc.horizon / rt,
                          "training_round_s": rt})
    return {"houses": list(houses), "agents": list(agents), "batch": batch, "cells": cells}


@dataclasses.dataclass(frozen=True)
class CurveSizes:
    stack_counts: tuple[int, ...] = (1, 4, 16, 64)
    stack_rounds: int = 5  # timed rounds per team count (median)
    houses: tuple[int, ...] = (3, 6, 8, 12)
    agents: tuple[int, ...] = (2, 3, 4, 6)
    scale_batch: int = 1024  # episodes of the scaling table's rollout
    scale_reps: int = 3
    scale_rounds: int = 3


SIZES = {"full": CurveSizes(), "quick": CurveSizes(stack_rounds=3, scale_batch=256),
         "tiny": CurveSizes(stack_counts=(1, 2), stack_rounds=1, houses=(3,), agents=(2,), scale_batch=8,
                            scale_reps=1, scale_rounds=1)}


def run(size: str) -> dict:
    cs = SIZES[size]
    return {"stacking": stacking(cs.stack_counts, cs.stack_rounds),
            "scaling": scaling(cs.houses, cs.agents, cs.scale_batch, cs.scale_reps, cs.scale_rounds)}
