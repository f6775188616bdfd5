"""`htlab bench`'s planner section: the planner (core.potential.planner) over 2000 trials of a 3-house,
3-agent team (fig4-nh1), target at most 2 s of one core. In a fresh child process, so the exact solve and
the tables are not already cached: the solve with its tables and the rollout are timed (CPU seconds of
this process, time.process_time, on one thread) and together (wall), then the rollout again with the tables
cached (what a second evaluation of the same capabilities costs). Cold, the tables are read from the solve
itself (core.potential.planner.tables_for); the breakdown then times the solve alone (the potential's) and
the tables by a second backward pass."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

TARGET_S = 2.0  # issue 22, item 4: at most 2 s of one core for 2000 trials of a 3 x 3 team
PRESET = "fig4-nh1"


def child(trials: int) -> dict:
    """One cold planner evaluation, piece by piece (run in a fresh process)."""
    import torch

    torch.set_num_threads(1)
    from core.evaluation.evaluate import (
        EvalConfig,
        baseline_policy,
        eval_params,
        planner_policy,
        rollout,
        trial_keys,
    )
    from core.potential import exact, planner
    from core.spec import presets

    cfg = presets.get_preset(PRESET)
    ec = EvalConfig(trials=trials).validate(cfg.scenario)
    params = eval_params(cfg.scenario, [cfg.team], ec)
    keys, horizon = trial_keys(ec, 1), cfg.scenario.horizon
    warm = EvalConfig(trials=2).validate(cfg.scenario)  # the env's kernels load on a first step: not the planner
    p2 = eval_params(cfg.scenario, [cfg.team], warm)
    rollout(p2, trial_keys(warm, 1), baseline_policy("stay", p2), horizon)
    w0, c0 = time.perf_counter(), time.process_time()
    tab = planner.tables_for(params)  # cold: the solve, with the tables read from its own backups
    c1 = time.process_time()
    res = rollout(params, keys, planner_policy(params, [cfg.team])[0], horizon)
    c2, w2 = time.process_time(), time.perf_counter()
    again = rollout(params, keys, planner_policy(params, [cfg.team])[0], horizon)  # the tables cached
    c3 = time.process_time()
    exact._SOLVED.clear()  # the breakdown: the solve alone (the potential's), then the tables by one more pass
    c4 = time.process_time()
    sol = exact.solved(params)
    c5 = time.process_time()
    planner.DeviationTables.build(sol)
    c6 = time.process_time()
    return {"preset": PRESET, "houses": cfg.scenario.houses, "agents": cfg.team.n, "trials": trials,
            "states": sol.problem.states, "table_mib": tab.nbytes / 2**20, "solve_tables_cpu_s": c1 - c0,
            "rollout_cpu_s": c2 - c1, "cpu_s": c2 - c0, "wall_s": w2 - w0, "warm_cpu_s": c3 - c2,
            "solve_cpu_s": c5 - c4, "tables_cpu_s": c6 - c5, "score": float(res.score.mean()),
            "same_again": bool((again.score == res.score).all()), "target_s": TARGET_S}


def run(trials: int) -> dict:
    root = str(Path(__file__).resolve().parents[1])
    envv = {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}
    code = f"import json; from bench.planner import child; print(json.dumps(child({trials})))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=envv)
    return json.loads(r.stdout.strip().splitlines()[-1])


def lines(p: dict) -> list[str]:
    return [f"planner ({p['preset']}: {p['houses']} houses x {p['agents']} agents, {p['trials']} trials, one thread), "
            "CPU seconds:",
            f"  cold {p['cpu_s']:.2f} s (target {p['target_s']:.0f} s; wall {p['wall_s']:.2f} s) = the solve with its "
            f"tables {p['solve_tables_cpu_s']:.2f} ({p['table_mib']:.0f} MiB) + rollout {p['rollout_cpu_s']:.2f}; "
            f"the rollout again, tables cached, {p['warm_cpu_s']:.2f}",
            f"  the solve alone {p['solve_cpu_s']:.2f}, the tables by a second pass {p['tables_cpu_s']:.2f}; "
            f"score {p['score']:.3f}"]
