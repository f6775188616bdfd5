"""The learner tuning set of docs/model.md ("A learner that reaches the planner"): a learner trained on the
four tuning teams (mixA, mixB, two, 4h; never a fig4 team), seeds 100-102 stacked, 3000 episodes, each seed
evaluated on 2000 trials (seed 20 000) beside its planner; prints one line per team and, with --jsonl, appends
one JSON row per team (the learner, each seed's mean, their mean, the planner's, the process CPU seconds).

    python -m bench.learner_tuning --learner '{"algorithm": "guided", "guide_fraction": 0.5}' --tag P2-0.5
    python -m bench.learner_tuning --learner paper --teams two,4h --jsonl tuning.jsonl
    python -m bench.learner_tuning --learner guided --seeds 103,104,105   # more seeds where a decision is at the edge

Torch runs on one thread, so CPU seconds compare across learners measured the same way (criterion 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np
import torch

from core.evaluation.evaluate import PLANNER, EvalConfig, evaluate_baselines, evaluate_nets
from core.learning.config import TrainConfig, learner_from_dict
from core.learning.learner import make_trainer
from core.spec.presets import DISASTER_RELIEF
from core.spec.specs import AgentSpec, SpecError, TeamSpec, to_dict


def _team(*caps: tuple[int, int]) -> TeamSpec:
    return TeamSpec(tuple(AgentSpec(fire=f, rescue=r, sensing=2, comm=2) for f, r in caps)).validate()


# the teams of docs/model.md's "Learner ablations" (sensing and comm 2, all rational, belief reward)
TUNING = {
    "mixA": (DISASTER_RELIEF, _team((3, 1), (1, 3), (2, 2))),
    "mixB": (DISASTER_RELIEF, _team((1, 2), (2, 1), (3, 3))),
    "two": (DISASTER_RELIEF, _team((3, 2), (2, 3))),
    "4h": (dataclasses.replace(DISASTER_RELIEF, houses=4).validate(), _team((3, 2), (2, 3), (2, 2))),
}
SEEDS = (100, 101, 102)


def run_team(name: str, learner, episodes: int = 3000, trials: int = 2000, seeds=SEEDS) -> dict:
    sc, tm = TUNING[name]
    cfgs = [TrainConfig(sc, tm, episodes=episodes, seed=s, learner=learner).validate() for s in seeds]
    c0 = time.process_time()
    tr = make_trainer(cfgs).run()
    cpu = time.process_time() - c0
    ec = EvalConfig(trials=trials).validate(sc)
    scores = [float(r.score.mean()) for r in evaluate_nets(tr.online, [tm] * len(cfgs), sc, ec)]
    planner = float(evaluate_baselines(sc, tm, EvalConfig(trials=trials, baselines=(PLANNER,)))[PLANNER].score.mean())
    return {"team": name, "scores": scores, "mean": float(np.mean(scores)), "planner": planner,
            "margin": float(np.mean(scores)) - (planner - 0.1), "cpu_seconds": cpu, "episodes": episodes,
            "seeds": list(seeds), "learner": to_dict(learner)}


def learner_arg(text: str):
    """--learner: a learner's name or a JSON object of its fields; None after a one-line error on stderr."""
    try:
        return learner_from_dict(json.loads(text) if text.lstrip().startswith("{") else text)
    except (SpecError, json.JSONDecodeError) as e:
        print(f"htlab: --learner: {e}", file=sys.stderr)
        return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.learner_tuning", description=__doc__.split("\n\n")[0])
    ap.add_argument("--learner", default="paper", help="a learner's name or a JSON object of its fields")
    ap.add_argument("--teams", default=",".join(TUNING), help=f"comma-separated among {', '.join(TUNING)}")
    ap.add_argument("--episodes", type=int, default=3000)
    ap.add_argument("--seeds", default=",".join(map(str, SEEDS)),
                    help="comma-separated training seeds (default the tuning set's 100,101,102; never 0-4: fig4's)")
    ap.add_argument("--tag", default="", help="a name for the rows")
    ap.add_argument("--jsonl", default="", help="append one JSON row per team to this file")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    learner = learner_arg(a.learner)
    if learner is None:
        return 2
    try:
        seeds = tuple(int(x) for x in a.seeds.split(","))
    except ValueError:
        seeds = ()
    if not seeds or any(s < 5 for s in seeds):
        print(f"htlab: --seeds: comma-separated integers >= 5 (0-4 are the held-out fig4 seeds), got {a.seeds!r}",
              file=sys.stderr)
        return 2
    teams = a.teams.split(",")
    bad = [t for t in teams if t not in TUNING]
    if bad:
        print(f"htlab: --teams: unknown {', '.join(bad)}; among {', '.join(TUNING)}", file=sys.stderr)
        return 2
    for name in teams:
        row = {"tag": a.tag, **run_team(name, learner, a.episodes, seeds=seeds)}
        print(f"{a.tag or learner.algorithm} {name}: {' '.join(f'{s:.3f}' for s in row['scores'])} mean "
              f"{row['mean']:.3f}, planner {row['planner']:.3f}, margin {row['margin']:+.3f}, "
              f"cpu {row['cpu_seconds']:.0f} s", flush=True)
        if a.jsonl:
            with open(a.jsonl, "a") as f:
                f.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
