"""`htlab search --config SPACE.json --out DIR [--workers N]`: a design search over team compositions, both
stages on N local worker processes (default one per CPU; 1: in this process).

The same pipeline as a search job on the server (core.experiments.search): stage one ranks every admissible
composition by its potential and scores it by its planner (each agent alone from its own belief; no
training), stage two trains the top ones and a few random others stacked with
successive halving over seeds and episodes. Prints the ranked table; writes summary.json and
ranked.csv, scatter.csv, pareto.csv to --out. SPACE.json is the API's search body (kind optional):

    {"team_size": 3, "ranges": {"fire": [0, 5], "rescue": [0, 5]}, "fixed": {"sensing": 2, "comm": 2},
     "budget": {"mean": {"fire": 2, "rescue": 2}}, "top": 4, "seeds": 3, "episodes": 3000, "trials": 1000}
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from core.experiments import search
from core.experiments.search_space import SearchSpace
from core.spec.specs import SpecError

from .. import search_csv
from ..csvout import write_csv
from ..executors.processes import run_potentials
from ..progress import Progress
from ..versioning import code_version
from .workers import add_workers, workers
from .workers import run as run_workers


def add_parser(sub):
    p = sub.add_parser("search", help="design search: rank compositions by potential, train the top ones",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("--config", type=Path, required=True, help="JSON file with the search space (the API's body)")
    p.add_argument("--out", type=Path, required=True, help="directory for summary.json and the CSVs")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a top-level field of the space (JSON value), e.g. --set episodes=200")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_workers(p, " for both stages (stage one's potentials, each rung's runs)")
    p.set_defaults(func=run)
    return p


def _read(args) -> dict:
    d = json.loads(args.config.read_text())
    if not isinstance(d, dict):
        raise ValueError("the space must be a JSON object")
    d.pop("kind", None)
    d.pop("tags", None)
    for item in args.set:
        k, _, v = item.partition("=")
        try:
            d[k.strip()] = json.loads(v)
        except ValueError:
            d[k.strip()] = v
    return d


def table(res: dict, limit: int | None = None) -> str:
    rows = res["ranked"][:limit] if limit else res["ranked"]
    head = f"{'rank':>4}  {'composition':<24}{'potential':>10}  {'method':<9}{'planner':>8} {'p.rank':>6}" \
           f"{'cost':>7}  {'trained':<8}{'rungs':>5}{'score':>9}  {'95% CI (seeds)':<18}{'failure':>8}"
    out = [head]
    for r in rows:
        ci = r["score_ci95"]
        pl = "-" if r.get("planner") is None else f"{r['planner']:.3f}"
        out.append(f"{r['rank']:>4}  {r['label']:<24}{r['potential']:>10.4f}  {r['method']:<9}{pl:>8} "
                   f"{r.get('planner_rank') or '-':>6}{r['cost']:>7.1f}  "
                   f"{r['selected'] or '':<8}{r['stage'] or '':>5}"
                   + (f"{r['score']:>9.3f}  " if r["score"] is not None else f"{'':>9}  ")
                   + (f"[{ci[0]:.3f}, {ci[1]:.3f}]".ljust(18) if ci else " " * 18)
                   + (f"{100 * r['failure_rate']:>7.1f}%" if r["failure_rate"] is not None else ""))
    return "\n".join(out)


def run(args: argparse.Namespace) -> int:
    try:
        space = SearchSpace.from_dict(_read(args))
    except (OSError, ValueError) as e:  # SpecError is a ValueError: one line naming the field
        where = "" if isinstance(e, SpecError) else "--config: "
        print(f"htlab search: {where}{e}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    print(f"stage one: {space.count(space.enumerate_max)} admissible compositions (counted to "
          f"{space.enumerate_max}) of {space.team_size} agents; rungs {space.rung_budgets()} (seeds, episodes)",
          file=sys.stderr)
    n = workers(args.workers)
    bar = _Bars("stage one: potential, then planner", "team", args.quiet)
    solve = None if n == 1 else (lambda comps: run_potentials(space, comps, n, bar))  # on n worker processes
    rows, info = search.stage_one(space, on_progress=bar, solve=solve)
    bar.close()
    print(f"stage one: {info['ranked']} compositions ranked by potential ({info['mode']}, "
          f"{', '.join(info['methods'])}) and by planner ({info['planner_trials']} trials each, "
          f"{', '.join(info['planner_methods'])}) in {info['seconds']:.1f} s", file=sys.stderr)
    selected = search.select(space, rows)
    bar = _Bars("stage two: rung", "ep", args.quiet)
    trainer = search.local_trainer(space, bar, run=lambda plan, progress: run_workers([plan], n, progress)[0])
    history = search.halving(space, [c for c, _ in selected], trainer)
    bar.close()
    res = search.results(space, rows, selected, history, info)
    res["code_version"] = code_version()
    res["seconds"] = time.perf_counter() - t0
    (args.out / "summary.json").write_text(json.dumps(res, indent=1, allow_nan=False, default=_plain))
    for name, (rows_of, cols) in search_csv.TABLES.items():
        write_csv(args.out / f"{name}.csv", rows_of(res), cols)
    print(table(res))
    sc = res["scatter"]

    def rho(r, p):
        return "n/a" if r is None else f"{r:.3f} (p = {p:.3g})"

    print(f"\nlearned score at the first rung ({sc['seeds']} seeds x {sc['episodes']} episodes) over "
          f"{len(sc['points'])} compositions: Spearman against the potential {rho(sc['spearman'], sc['p_value'])}, "
          f"against the planner {rho(sc.get('spearman_planner'), sc.get('p_value_planner'))}; potential against "
          f"planner over all {info['ranked']}: "
          f"{rho(info['spearman_potential_planner'], info['p_value_potential_planner'])}; Pareto front (score, "
          f"failure, cost): ranks {', '.join(map(str, res['pareto']['front']))}")
    print(f"wrote {args.out / 'summary.json'} and ranked.csv, scatter.csv, pareto.csv ({res['seconds']:.0f} s)")
    return 0


class _Bars:
    """(done, total) callbacks onto server.progress bars: a new bar whenever the total changes (each rung)."""

    def __init__(self, desc: str, unit: str, quiet: bool):
        self.desc, self.unit, self.quiet = desc, unit, quiet
        self.bar, self.total, self.done, self.count = None, None, 0, 0

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        if total != self.total or done < self.done:
            self.close()
            self.count += 1
            self.bar, self.total, self.done = Progress(total, f"{self.desc} {self.count}"
                                                       if "rung" in self.desc else self.desc, self.unit), total, 0
        self.bar.update(done - self.done)
        self.done = done

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.bar = None


def _plain(x):
    if hasattr(x, "item"):
        return x.item()
    if isinstance(x, tuple):
        return list(x)
    raise TypeError(f"not JSON: {type(x).__name__}")
