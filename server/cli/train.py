"""`htlab train` and `htlab evaluate`: a run directory holds config.json, state.pt
(the checkpoint), curve.csv and, after evaluation, evaluation.csv/.json."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from core import checkpoint
from core.configs import build_config
from core.evaluation import EvalConfig, evaluate_baselines, evaluate_nets, report
from core.learner import Trainer, curve_table

from ..csvout import write_csv
from ..progress import Progress
from ..versioning import code_version


def add_parsers(sub) -> None:
    t = sub.add_parser("train", help="train a team (decentralised DQN on beliefs)")
    src = t.add_mutually_exclusive_group()
    src.add_argument("--config", type=Path, help="JSON file with a full TrainConfig")
    src.add_argument("--preset", help="a named preset, e.g. fig4-nh1 (see `htlab model --help`)")
    t.add_argument("--episodes", type=int)
    t.add_argument("--seed", type=int)
    t.add_argument("--horizon", type=int)
    t.add_argument("--reward", choices=["belief", "system"])
    t.add_argument("--checkpoint-every", type=int, default=100, metavar="EPISODES")
    t.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    t.add_argument("--out", type=Path, required=True)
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


def run_train(args: argparse.Namespace) -> int:
    out: Path = args.out
    if args.resume:
        if not checkpoint.has_checkpoint(out):
            print(f"htlab train: --resume: no checkpoint in {out}", file=sys.stderr)
            return 2
        cfg, _ = checkpoint.read_config(out)
        if args.episodes:
            cfg = build_config(config=cfg.to_dict(), episodes=args.episodes)
        trainer = checkpoint.resume([out], [cfg])
    else:
        if not (args.config or args.preset):
            print("htlab train: give --preset NAME or --config FILE.json (or --resume)", file=sys.stderr)
            return 2
        if checkpoint.has_checkpoint(out):
            print(f"htlab train: {out} already holds a run; use --resume or another --out", file=sys.stderr)
            return 2
        config = json.loads(args.config.read_text()) if args.config else None
        cfg = build_config(args.preset, config, episodes=args.episodes, seed=args.seed, horizon=args.horizon,
                           reward=args.reward)
        trainer = Trainer([cfg])
    meta = {"code_version": code_version()}
    out.mkdir(parents=True, exist_ok=True)
    bar = Progress(cfg.episodes, f"train {cfg.preset or 'config'} seed {cfg.seed}")
    bar.update(min(trainer.episodes_done, cfg.episodes))
    last_ck = trainer.episodes_done
    while not trainer.finished:
        rows = trainer.run_round()[0]
        recent = trainer.curves[0][-20:]
        bar.update(len(rows), score=sum(r["system_score"] for r in recent) / len(recent))
        if trainer.episodes_done - last_ck >= args.checkpoint_every:
            checkpoint.save(trainer, 0, out, meta)
            write_csv(out / "curve.csv", curve_table(trainer.curves[0]))
            last_ck = trainer.episodes_done
    bar.close()
    checkpoint.save(trainer, 0, out, meta)
    write_csv(out / "curve.csv", curve_table(trainer.curves[0]))
    print(f"trained {cfg.episodes} episodes -> {out} (config.json, state.pt, curve.csv)")
    return 0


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
    write_csv(d / "evaluation.csv", res.rows())
    (d / "evaluation.json").write_text(json.dumps(summary, indent=2))
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"evaluation of {d} over {ec.trials} trials (evaluation.csv, evaluation.json)")
    print(f"{'policy':<10} {'mean score':>11} {'std':>8} {'95% CI':>20} {'failure':>8} {'done at':>8}"
          f" {'of potential':>13}")
    for name, s in [("team", summary["team"]), *summary["baselines"].items()]:
        ci = f"[{s['ci95'][0]:.3f}, {s['ci95'][1]:.3f}]"
        step = f"{s['completion_step_mean']:.1f}" if s["completion_step_mean"] is not None else "-"
        frac = "-" if s.get("potential_fraction") is None else f"{s['potential_fraction']:.1%}"
        print(f"{name:<10} {s['mean']:>11.3f} {s['std']:>8.3f} {ci:>20} {s['failure_rate']:>8.1%} {step:>8} {frac:>13}")
    if summary.get("potential"):
        from .potential import potential_line

        print(potential_line(summary["potential"]))
    return 0
