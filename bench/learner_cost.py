"""`htlab bench`'s learners section: the process CPU seconds per episode of each named learner
(core.learning.config.LEARNERS) on the same runs, fig4-nh1 with three seeds stacked, one torch thread, the
guided learners' guidance phase and TD phase both included (the first `guide_fraction` of the episodes is
guidance; the exact solve its targets need is timed too, as a run pays for it). Issue 22, item 4: the cost
per episode of a learner beside the paper learner's (criterion 2 of docs/model.md: at most 3x)."""

from __future__ import annotations

import time

import torch

from core.learning.config import LEARNERS, TrainConfig
from core.learning.learner import make_trainer
from core.potential import exact
from core.spec import presets

PRESET = "fig4-nh1"
SEEDS = (0, 1, 2)


def cost(name: str, episodes: int) -> dict:
    cfg = presets.get_preset(PRESET)
    lp = LEARNERS[name]
    configs = [TrainConfig(cfg.scenario, cfg.team, episodes=episodes, seed=s, learner=lp).validate() for s in SEEDS]
    exact._SOLVED.clear()  # a run's own solve is part of its cost
    c0, w0 = time.process_time(), time.perf_counter()
    make_trainer(configs).run()
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    return {"runs": len(configs), "episodes": episodes, "cpu_s": cpu, "wall_s": wall,
            "cpu_s_per_episode": cpu / (episodes * len(configs))}


def run(episodes: int) -> dict:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cost("paper", 8)  # warm-up: torch's kernels and the env's caches
        out = {name: cost(name, episodes) for name in LEARNERS}
    finally:
        torch.set_num_threads(threads)
    paper = out["paper"]["cpu_s_per_episode"]
    return {"preset": PRESET, "learners": out,
            "vs_paper": {k: v["cpu_s_per_episode"] / paper for k, v in out.items()}}


def lines(r: dict) -> list[str]:
    w = max(map(len, r["learners"]))
    return [f"learners ({r['preset']}, {len(SEEDS)} seeds stacked, one thread), CPU per episode of one run:",
            *(f"  {k:<{w}} {1000 * v['cpu_s_per_episode']:.2f} ms  ({r['vs_paper'][k]:.2f}x paper; "
              f"{v['episodes']} episodes x {v['runs']} runs in {v['cpu_s']:.1f} s)" for k, v in r["learners"].items())]
