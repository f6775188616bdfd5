"""`htlab train` and `htlab evaluate`: a run directory holds config.json, state.pt
(the checkpoint), curve.csv and, after evaluation, evaluation.csv (one row per trial and policy: the team
and every baseline, the planner among them) and evaluation.json.

`htlab train --seeds N` trains N seeds of one config stacked through core.experiments.pipeline (seeds S..S+N-1
from --seed S or the config's), in stacks on the local worker processes (--workers, default one per CPU, at
most one per seed; every count gives the same numbers), each saved as a run directory DIR/seed<s>/; with
`--trials T` every seed is evaluated on the same T trials beside the baselines and the potential and
the evaluation table printed (each seed, the seeds pooled, the baselines)."""

from __future__ import annotations

import argparse
import functools
import json
import sys
from dataclasses import replace
from pathlib import Path

from core.evaluation.evaluate import EvalConfig, evaluate_baselines, evaluate_nets, report
from core.experiments import pipeline
from core.experiments.configs import build_config
from core.learning import checkpoint
from core.learning.config import ALGORITHMS, DEFAULT_LEARNER
from core.learning.curves import curve_table
from core.spec.specs import SpecError

from ..csvout import write_csv
from ..executors.processes import run_plans
from ..progress import Progress
from ..versioning import code_version
from .workers import add_workers, workers

SEEDS_MAX = 64


def add_parsers(sub) -> None:
    t = sub.add_parser("train", help="train a team (decentralised DQN on beliefs)")
    src = t.add_mutually_exclusive_group()
    src.add_argument("--config", type=Path, help="JSON file with a full TrainConfig")
    src.add_argument("--preset", help="a named preset, e.g. fig4-nh1 (see `htlab model --help`)")
    t.add_argument("--episodes", type=int)
    t.add_argument("--seed", type=int)
    t.add_argument("--horizon", type=int)
    t.add_argument("--reward", choices=["belief", "system"])
    t.add_argument("--learner", choices=ALGORITHMS,
                   help=f"the learner (default {DEFAULT_LEARNER}; paper: the paper's Algorithm 1; docs/model.md)")
    t.add_argument("--seeds", type=int, default=1, metavar="N",
                   help=f"train N seeds (--seed, --seed+1, ...) stacked, each in OUT/seed<s>/ (1..{SEEDS_MAX})")
    t.add_argument("--trials", type=int, default=0, metavar="T",
                   help="then evaluate every seed on T trials beside the baselines and print the table")
    t.add_argument("--checkpoint-every", type=int, default=100, metavar="EPISODES")
    t.add_argument("--resume", action="store_true", help="continue from the checkpoint(s) in --out")
    t.add_argument("--out", type=Path, required=True)
    add_workers(t, " for --seeds (at most one per seed)")
    t.set_defaults(func=run_train)

    e = sub.add_parser("evaluate", help="evaluate a trained run directory")
    e.add_argument("dir", type=Path)
    e.add_argument("--trials", type=int, default=2000)
    e.add_argument("--seed", type=int)
    e.add_argument("--sudden-event", type=int, metavar="STEP")
    e.add_argument("--deadline", type=int, metavar="STEP")
    e.add_argument("--horizon", type=int)
    e.add_argument("--auxiliary", action="store_true", default=None, help="auxiliary houses active (start at max)")
    e.add_argument("--heavy", action="store_true", help="heavy initial demands (>= 3)")
    e.add_argument("--json", action="store_true", help="print the summary as JSON")
    e.set_defaults(func=run_evaluate)


def _fail(text: str) -> int:
    print(f"htlab train: {text}", file=sys.stderr)
    return 2


def _run_dirs(out: Path, seeds: list[int]) -> list[Path]:
    """One seed: OUT itself (as before --seeds); several: OUT/seed<s>/."""
    return [out] if len(seeds) == 1 else [out / f"seed{s}" for s in seeds]


def _resumed(args) -> tuple[list, list[Path]] | int:
    out: Path = args.out
    dirs = [out] if checkpoint.has_checkpoint(out) else sorted(
        (d for d in out.glob("seed*") if checkpoint.has_checkpoint(d)), key=lambda d: int(d.name[4:] or 0))
    if not dirs:
        return _fail(f"--resume: no checkpoint in {out}")
    cfgs = [checkpoint.read_config(d)[0] for d in dirs]
    if args.episodes:
        cfgs = [build_config(config=c.to_dict(), episodes=args.episodes) for c in cfgs]
    return cfgs, dirs


def _fresh(args) -> tuple[list, list[Path]] | int:
    if not (args.config or args.preset):
        return _fail("give --preset NAME or --config FILE.json (or --resume)")
    config = json.loads(args.config.read_text()) if args.config else None
    cfg = build_config(args.preset, config, episodes=args.episodes, seed=args.seed, horizon=args.horizon,
                       reward=args.reward, learner=args.learner)
    seeds = [cfg.seed + i for i in range(args.seeds)]
    cfgs = [replace(cfg, seed=s).validate() for s in seeds]
    dirs = _run_dirs(args.out, seeds)
    held = [d for d in dirs if checkpoint.has_checkpoint(d)]
    if held:
        return _fail(f"{held[0]} already holds a run; use --resume or another --out")
    return cfgs, dirs


def run_train(args: argparse.Namespace) -> int:
    if not 1 <= args.seeds <= SEEDS_MAX:
        return _fail(f"--seeds: must be an integer in 1..{SEEDS_MAX}, got {args.seeds}")
    if args.trials < 0:
        return _fail(f"--trials: must be 0 (no evaluation) or more, got {args.trials}")
    got = _resumed(args) if args.resume else _fresh(args)
    if isinstance(got, int):
        return got
    cfgs, dirs = got
    ec = None
    if args.trials:
        try:
            ec = EvalConfig(trials=args.trials).validate(cfgs[0].scenario, "--trials")
        except SpecError as e:
            return _fail(str(e))
    if (why := cfgs[0].untrained()) is not None:  # trained anyway: a smoke run may mean it; said before it starts
        print(f"htlab train: warning: {why}", file=sys.stderr)
    labels = [f"seed{c.seed}" for c in cfgs]
    variant = cfgs[0].preset or "config"
    plan = pipeline.make_plan(variant, cfgs, ec, labels=labels, variants=[variant] * len(cfgs), baselines_once=True)
    dir_of = dict(zip(labels, dirs, strict=True))
    meta = {"code_version": code_version()}
    seeds = f"seed {cfgs[0].seed}" if len(cfgs) == 1 else f"seeds {cfgs[0].seed}..{cfgs[-1].seed}"
    bar = Progress(plan.total_episodes, f"train {variant} {seeds}")
    n = min(workers(args.workers), len(cfgs))
    if n > 1:  # the seeds cut into stacks on n worker processes, each saving its own runs' checkpoints
        hooks_for = functools.partial(piece_hooks, dir_of=dir_of, checkpoint_every=args.checkpoint_every,
                                      resume=args.resume, meta=meta)
        shown = [0]

        def progress(done: int, _total: int) -> None:
            bar.update(done - shown[0])
            shown[0] = done

        results = run_plans([plan], n, progress, hooks_for=hooks_for)[0]
    else:
        results = {}
        for g in plan.groups:  # the seeds of one config share a Trainer: one group
            gdirs = [dir_of[lab] for lab in g.labels]
            results.update(pipeline.run_group(g, _hooks(args, gdirs, meta, bar), plan.baselines))
    bar.close()
    where = str(args.out) if len(dirs) == 1 else f"{args.out}/seed<s>/"
    print(f"trained {len(cfgs)} run{'s' if len(cfgs) > 1 else ''} of {cfgs[0].episodes} episodes -> {where} "
          "(config.json, state.pt, curve.csv)")
    if ec is not None:
        _report(plan, results, dir_of, ec, args.out)
    return 0


def _saver(dirs: list[Path], meta: dict):
    def save(trainer) -> None:
        for k, d in enumerate(dirs):
            checkpoint.save(trainer, k, d, meta)
            write_csv(d / "curve.csv", curve_table(trainer.curves[k]))

    return save


def piece_hooks(piece: pipeline.Group, *, dir_of: dict[str, Path], checkpoint_every: int, resume: bool,
                meta: dict) -> pipeline.Hooks:
    """A worker process's hooks for its stack of seeds (run_plans(hooks_for=...)): each run's checkpoint and
    curve.csv in its own directory, and --resume from them, as in one process."""
    dirs = [dir_of[lab] for lab in piece.labels]
    return pipeline.Hooks(checkpoint=_saver(dirs, meta), checkpoint_every=checkpoint_every,
                          resume=(lambda configs: checkpoint.resume(dirs, configs)) if resume else None)


def _hooks(args, dirs: list[Path], meta: dict, bar: Progress) -> pipeline.Hooks:
    save = _saver(dirs, meta)

    def on_round(trainer, rows) -> None:
        recent = [r["system_score"] for c in trainer.curves for r in c[-20:]]
        bar.update(sum(len(r) for r in rows), score=sum(recent) / max(1, len(recent)))

    def resume(configs):
        if not args.resume:
            return None
        trainer = checkpoint.resume(dirs, configs)
        bar.update(min(trainer.episodes_done, configs[0].episodes) * len(configs))
        return trainer

    return pipeline.Hooks(on_round=on_round, checkpoint=save, checkpoint_every=args.checkpoint_every, resume=resume)


def _report(plan: pipeline.Plan, results: dict[str, dict], dir_of: dict[str, Path], ec: EvalConfig,
            out: Path) -> None:
    """Every seed's evaluation.csv / evaluation.json (as `htlab evaluate` writes them) and the table."""
    first = next(r for r in results.values() if "baselines" in r)  # the baselines play the same trials
    protocol = {k: v for k, v in vars(ec).items() if k != "baselines"}
    rows = []
    for label, r in results.items():
        summary = r.get("report") or report(r["trials"], first["baselines"])
        summary.update(protocol=protocol, code_version=code_version())
        write_csv(dir_of[label] / "evaluation.csv", trial_rows(r["trials"], first["baselines"]), CSV_COLUMNS)
        (dir_of[label] / "evaluation.json").write_text(json.dumps(summary, indent=2))
        rows.append((f"team {label}" if len(results) > 1 else "team", summary["team"]))
    variant = pipeline.summarize(plan, results)["studies"][plan.name]["variants"][0]
    if len(results) > 1:
        rows.append((f"team, {len(results)} seeds pooled", variant))
        (out / "summary.json").write_text(json.dumps(variant, indent=2))
    base = first["report"]
    rows += list(base["baselines"].items())
    print(f"evaluation over {ec.trials} trials (seed {ec.seed}), every policy on the same trials"
          f"{'; summary.json' if len(results) > 1 else ''}")
    print_table(rows)
    print_notes(base)


CSV_COLUMNS = ["policy", "trial", "score", "completion_step", "failed", "completion_score"]


def trial_rows(team, baselines: dict) -> list[dict]:
    """evaluation.csv: one row per trial and policy (the team, then the baselines by name), as the API's
    /api/runs/{id}/evaluation.csv."""
    order = [("team", team), *sorted(baselines.items())]
    return [{"policy": name, **row} for name, res in order for row in res.rows()]


def print_notes(summary: dict) -> None:
    """The lines under the table saying what the optimum and the planner rows are."""
    from .potential import planner_line, potential_line

    if summary.get("potential"):
        print(potential_line(summary["potential"]))
    if summary.get("planner"):
        print(planner_line(summary["planner"]))


def _pct(x) -> str:
    return "-" if x is None else f"{x:.1%}"


def print_table(rows: list[tuple[str, dict]]) -> None:
    """Policy, mean score, std, 95% CI, failure rate, first completion step, the share of the way from random
    to the potential and to the planner."""
    width = max(10, *(len(name) for name, _ in rows))
    print(f"{'policy':<{width}} {'mean score':>11} {'std':>8} {'95% CI':>20} {'failure':>8} {'done at':>8}"
          f" {'of potential':>13} {'of planner':>11}")
    for name, s in rows:
        ci = f"[{s['ci95'][0]:.3f}, {s['ci95'][1]:.3f}]"
        step = f"{s['completion_step_mean']:.1f}" if s["completion_step_mean"] is not None else "-"
        print(f"{name:<{width}} {s['mean']:>11.3f} {s['std']:>8.3f} {ci:>20} {s['failure_rate']:>8.1%} {step:>8}"
              f" {_pct(s.get('potential_fraction')):>13} {_pct(s.get('planner_fraction')):>11}")


def run_evaluate(args: argparse.Namespace) -> int:
    d: Path = args.dir
    if not checkpoint.has_checkpoint(d):
        print(f"htlab evaluate: no trained run in {d} (expected config.json and state.pt)", file=sys.stderr)
        return 2
    cfg, net = checkpoint.load_team(d)
    ec = EvalConfig(trials=args.trials, heavy=args.heavy, sudden_event=args.sudden_event, deadline=args.deadline,
                    horizon=args.horizon, auxiliary=args.auxiliary,
                    **({"seed": args.seed} if args.seed is not None else {}))
    ec = ec.validate(cfg.scenario)
    res = evaluate_nets(net, [cfg.team], cfg.scenario, ec)[0]
    base = evaluate_baselines(cfg.scenario, cfg.team, ec)
    summary = report(res, base)
    summary["protocol"] = {k: v for k, v in vars(ec).items() if k != "baselines"}
    summary["code_version"] = code_version()
    write_csv(d / "evaluation.csv", trial_rows(res, base), CSV_COLUMNS)
    (d / "evaluation.json").write_text(json.dumps(summary, indent=2))
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"evaluation of {d} over {ec.trials} trials (evaluation.csv, evaluation.json)")
    print_table([("team", summary["team"]), *summary["baselines"].items()])
    print_notes(summary)
    return 0
