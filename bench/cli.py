"""`htlab bench [--quick] [--json] [--html FILE]`: htlab's speed, measured side by side in one run.

Prints the thread counts and the machine with the figures. `--json` prints exactly one
JSON object (see bench.suite for what each figure is)."""

from __future__ import annotations

import argparse
import json
import sys

from .learner_cost import lines as learner_lines
from .planner import lines as planner_lines

SIZES = ("full", "quick", "tiny")


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("bench", help="measure rollout, training, evaluation and sweep speed side by side")
    p.add_argument("--quick", action="store_true", help="a reduced run (under 2 minutes on 2 cores)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--html", metavar="FILE",
                   help="also write a self-contained HTML page of the curves (stacking, scaling, potential)")
    p.add_argument("--threads", type=int, default=1, metavar="N",
                   help="threads: torch's for every learner (htlab's and the baseline's), and the batched "
                        "rollout split over N Python threads (default 1: every figure on one core)")
    p.add_argument("--only", type=_sections, metavar="SECTIONS",
                   help="comma-separated sections among rollout, training, sweep, potential, curves (the default: "
                        "all of these), load (50 clients for 40 s against a server whose workers a study keeps "
                        "busy) and fig4a (the full Fig. 4a study through the server against htlab reproduce, "
                        "projected to 16 cores); load and fig4a start their own server and take minutes")
    p.add_argument("--size", choices=SIZES, help=argparse.SUPPRESS)  # "tiny": the test's smoke run
    p.set_defaults(func=run)
    return p


def _sections(text: str) -> tuple[str, ...]:
    from .runner import SECTIONS

    names = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [n for n in names if n not in SECTIONS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"must be sections among {', '.join(SECTIONS)}, got {text!r}")
    return names


def _fmt_rate(x: float) -> str:
    return f"{x:,.0f}/s"


def _fmt_ratio(x) -> str:
    return "n/a" if x is None else f"{x:,.1f}x"


def table(r: dict) -> str:
    from .server_bench import table as server_table

    m = r["machine"]
    head = [f"htlab bench ({m['bench_size']}) on {m['processor']}, {m['cpu_count']} CPUs, {m['platform']}",
            f"threads: torch {m['torch_threads']}, BLAS {m['blas_threads']}; python {m['python']}, "
            f"numpy {m['numpy']}, torch {m['torch']}"]
    if not {"rollout", "training", "sweep", "potential", "stacking"} <= set(r):  # some sections only (--only)
        some = [*(planner_lines(r["planner"]) if "planner" in r else []),
                *(learner_lines(r["learners"]) if "learners" in r else [])]
        return "\n".join(head + some + server_table(r))
    return "\n".join(_core_table(r) + server_table(r))


def _core_table(r: dict) -> list[str]:
    ro, tr, sw, m = r["rollout"], r["training"], r["sweep"], r["machine"]
    race = tr["time_to_score"]
    rows = [
        f"htlab bench ({m['bench_size']}) on {m['processor']}, {m['cpu_count']} CPUs, {m['platform']}",
        f"threads: torch {m['torch_threads']}, BLAS {m['blas_threads']}; python {m['python']}, "
        f"numpy {m['numpy']}, torch {m['torch']}",
        "",
        f"rollout ({ro['scenario']}, {ro['agents']} agents, batch {ro['batch']}, {ro['threads']} thread(s)), "
        "agent-steps per second",
        f"  batched env + beliefs   {_fmt_rate(ro['batched'])}",
        f"  loop reference          {_fmt_rate(ro['reference'])}   ratio {_fmt_ratio(ro['ratio_reference'])}",
        f"  PettingZoo adapter loop {_fmt_rate(ro['pettingzoo'])}   ratio {_fmt_ratio(ro['ratio_pettingzoo'])}",
        "",
        f"training, env transitions per second ({tr['num_envs']} parallel episodes)",
        f"  batched learner         {_fmt_rate(tr['batched'])}",
        f"  per-agent DQN baseline  {_fmt_rate(tr['baseline'])}   ratio {_fmt_ratio(tr['ratio'])}",
        f"  time to the baseline's score {race['target_score']:.2f} on {race['preset']} "
        f"(random {race['random_score']:.2f}):",
        f"    baseline {race['baseline_s']:.1f} s ({race['baseline_reached_episodes']} episodes), batched "
        + (f"{race['batched_s']:.1f} s ({race['batched_episodes']} episodes)" if race["batched_s"] is not None
           else f"not reached in {race['batched_episodes']} episodes (score {race['batched_final_score']:.2f})")
        + f"   ratio {_fmt_ratio(tr['time_to_score_ratio'])}",
        "",
        f"evaluation: 2000 trials of a trained 3-agent team in {r['evaluation_2000_s']:.3f} s",
        f"sweep: {sw['teams']} teams x {sw['episodes']} episodes: stacked {sw['stacked_s']:.2f} s, "
        f"separate {sw['separate_s']:.2f} s (ratio {_fmt_ratio(sw['ratio'])}); "
        f"stacked = {sw['stacked_vs_one']:.2f}x one team alone",
        "",
        "stacking curve (one training round, 8 episodes per team, every network updating):",
        *(f"  {p['teams']:>3} teams  {p['round_s']:.3f} s  per team {1000 * p['per_team_s']:.1f} ms  "
          f"= {_fmt_ratio(p['vs_one'])} one team  memory {p['peak_rss_mib']:,.0f} MiB peak RSS, "
          f"{p['allocated_mib']:,.0f} MiB allocated" for p in r["stacking"]["points"]),
        "",
        "scaling (houses x agents): rollout agent-steps/s, training transitions/s of one team",
        *(f"  {c['houses']:>2} houses x {c['agents']} agents  rollout {_fmt_rate(c['rollout'])}  "
          f"training {_fmt_rate(c['training'])}" for c in r["scaling"]["cells"]),
        "",
        "potential (exact optimum), wall / CPU seconds:",
        *(f"  {k}  {v['seconds']:.2f} / {v['cpu_seconds']:.2f} s  ({v['states']:,} states, "
          f"{v['peak_mib']:.0f} MiB)" for k, v in r["potential"].items()),
        *(["", *planner_lines(r["planner"])] if "planner" in r else []),
        *(["", *learner_lines(r["learners"])] if "learners" in r else []),
    ]
    return rows


def run(args: argparse.Namespace) -> int:
    import torch

    from . import runner

    torch.set_num_threads(max(1, args.threads))
    size = args.size or ("quick" if args.quick else "full")
    progress = None if args.json else (lambda msg: print(f"... {msg}", file=sys.stderr, flush=True))
    result = runner.run(size, progress, threads=max(1, args.threads), **({"only": args.only} if args.only else {}))
    if args.html:
        if "stacking" not in result:
            print("htlab bench: --html draws the stacking curve and scaling table: add curves to --only",
                  file=sys.stderr)
            return 2
        from .page import write

        write(result, args.html)
    if args.json:
        print(json.dumps(result))
    else:
        print(table(result))
    return 0
