"""`htlab sweep`: vary one field (or two, a grid) over values x seeds, trained stacked through core.experiments.pipeline
(on --workers local processes, default one per CPU), as a sweep job does on the server; prints a table
and writes summary.json and one CSV per chart (score, failure, completion, curves, points) to --out.

    htlab sweep --preset fig4-nh1 --vary theta=0.5,1,2,5 --agents 0 --seeds 3 --out DIR
    htlab sweep --preset fig4-nh1 --vary theta=0.5:5:4 --vary b_th=0.5,0.9 --out DIR   (a 4 x 2 grid)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from core.experiments import sweep
from core.spec.specs import SpecError

from ..csvout import write_csv
from ..progress import Progress
from ..versioning import code_version
from .workers import add_workers, workers
from .workers import run as run_workers

NONE_WORDS = ("null", "none", "rational", "off")


def add_parser(sub):
    p = sub.add_parser("sweep", help="vary one or two fields over values x seeds; a table, summary.json and CSVs")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--preset", help="a named preset, e.g. fig4-nh1")
    src.add_argument("--config", type=Path, help="JSON file with a full TrainConfig (team and scenario)")
    src.add_argument("--spec", type=Path, help="JSON file with a whole sweep spec (as the API's sweep job body)")
    p.add_argument("--vary", action="append", default=[], metavar="FIELD=VALUES",
                   help="a field and its values: a list (theta=0.5,1,2,5; null = rational / off) or a range "
                        "lo:hi:n (n values evenly spaced from lo to hi); twice for a grid")
    p.add_argument("--agents", action="append", default=[], metavar="LIST",
                   help="agent fields: the agents taking the values (0,2 or all; the default all); one per --vary "
                        "in order, or one for every agent field")
    p.add_argument("--seeds", type=int, help=f"seeds per point (default {sweep.DEFAULT_SEEDS})")
    p.add_argument("--seed", type=int, help="first seed (default the config's)")
    p.add_argument("--episodes", type=int, help="training episodes per run")
    p.add_argument("--trials", type=int, help=f"evaluation trials per run (default {sweep.DEFAULT_TRIALS})")
    p.add_argument("--num-envs", type=int, help="parallel episodes per training round")
    p.add_argument("--name", help="a name for the sweep")
    add_workers(p)
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(func=run)
    return p


def parse_value(text: str):
    t = text.strip()
    if t.lower() in NONE_WORDS:
        return None
    for conv in (int, float):
        try:
            return conv(t)
        except ValueError:
            pass
    return t


def parse_values(field: str, text: str, at: str) -> list:
    """'0.5,1,2' -> [0.5, 1, 2]; 'lo:hi:n' -> n values evenly spaced from lo to hi (integers for an int field)."""
    if ":" in text and "," not in text:
        parts = text.split(":")
        try:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        except (IndexError, ValueError):
            raise SpecError(at, f"a range is lo:hi:n (e.g. 0.5:5:4), got {text!r}") from None
        if len(parts) != 3 or not 1 <= n <= sweep.MAX_VALUES:
            raise SpecError(at, f"a range is lo:hi:n with n in 1..{sweep.MAX_VALUES}, got {text!r}")
        vals = [lo + (hi - lo) * k / (n - 1) if n > 1 else lo for k in range(n)]
        bound = sweep.FIELDS.get(sweep.canonical(field) or "")
        if bound is not None and bound.kind == "int":
            if any(abs(v - round(v)) > 1e-9 for v in vals):
                raise SpecError(at, f"{field} takes integers; {text!r} does not give whole steps")
            return [round(v) for v in vals]
        return [round(v, 12) for v in vals]
    return [parse_value(x) for x in text.split(",") if x.strip()]


def parse_agents(text: str, at: str):
    if text.strip().lower() == "all":
        return "all"
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise SpecError(at, f"must be all or agent indices like 0,2, got {text!r}") from None


def spec_from_args(args: argparse.Namespace) -> dict:
    spec: dict = json.loads(args.spec.read_text()) if args.spec else {}
    if args.preset:
        spec["preset"] = args.preset
    if args.config:
        spec["config"] = json.loads(args.config.read_text())
    vary = []
    for i, item in enumerate(args.vary):
        field, eq, values = item.partition("=")
        if not eq:
            raise SpecError(f"--vary[{i}]", f"must be FIELD=VALUES, got {item!r}")
        vary.append({"field": field.strip(), "values": parse_values(field.strip(), values, f"--vary[{i}]")})
    if len(args.agents) > 1 and len(args.agents) != len(vary):
        raise SpecError("--agents", f"give one --agents for every --vary ({len(vary)}), or one for all")
    agent_entries = [v for v in vary if sweep.canonical(v["field"]) in sweep.AGENT_FIELDS]
    for i, text in enumerate(args.agents):
        targets = agent_entries if len(args.agents) == 1 else [vary[i]]
        for v in targets:
            v["agents"] = parse_agents(text, f"--agents[{i}]")
    if vary:
        spec["vary"] = vary
    for key in ("seeds", "seed", "episodes", "trials", "num_envs", "name"):
        if getattr(args, key) is not None:
            spec[key] = getattr(args, key)
    return spec


def _f(x, digits: int = 3) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def table(summary: dict) -> list[str]:
    head = f"{'point':<28} {'score':>8} {'95% CI (seeds)':>20} {'failure':>8} {'done at':>8} {'of potential':>13}" \
           f" {'of planner':>11} {'optimum':>8} {'planner':>8} {'random':>8}"
    lines = [head]
    for pt in summary["points"]:
        s, ci = pt["score"], pt["score"]["ci95"]
        ci_text = f"[{_f(ci[0])}, {_f(ci[1])}]" if ci else "-"
        frac = pt["potential_fraction"]["mean"]
        pfrac = (pt.get("planner_fraction") or {}).get("mean")
        base = pt.get("baselines", {})
        lines.append(f"{pt['label'][:28]:<28} {_f(s['mean']):>8} {ci_text:>20} "
                     f"{_f(pt['failure_rate']['mean'], 2):>8} {_f(pt['completion_step']['mean'], 1):>8} "
                     f"{'-' if frac is None else f'{frac:.1%}':>13} {'-' if pfrac is None else f'{pfrac:.1%}':>11} "
                     f"{_f(base.get('optimum', {}).get('mean')):>8} {_f(base.get('planner', {}).get('mean')):>8} "
                     f"{_f(base.get('random', {}).get('mean')):>8}")
    return lines


def write_outputs(summary: dict, out: Path) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False))
    names = ["summary.json"]
    for chart in sweep.CHARTS:
        columns, rows = sweep.chart_rows(summary, chart)
        write_csv(out / f"{chart}.csv", rows, columns)
        names.append(f"{chart}.csv")
    return names


def run(args: argparse.Namespace) -> int:
    spec = sweep.parse(spec_from_args(args))  # a SpecError is printed by the CLI as one line naming the field
    plan = sweep.plan(spec)
    bar = Progress(plan.total_episodes, f"sweep {spec.name}: {len(plan.points)} points x {spec.seeds} seeds")
    last = [0]

    def progress(done: int, _total: int) -> None:
        bar.update(done - last[0])
        last[0] = done

    t0 = time.monotonic()
    results = run_workers([plan], workers(args.workers), progress)[0]
    bar.close()
    summary = {**plan.summary(results), "meta": {"code_version": code_version(), "elapsed_s": time.monotonic() - t0}}
    names = write_outputs(summary, args.out)
    print("\n".join(table(summary)))
    print(f"{spec.runs} runs ({len(plan.points)} points x {spec.seeds} seeds, {spec.base.episodes} episodes, "
          f"{spec.trials} trials) in {summary['meta']['elapsed_s']:.0f} s -> {args.out} ({', '.join(names)})",
          file=sys.stdout)
    return 0
