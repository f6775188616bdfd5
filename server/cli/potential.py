"""`htlab potential --preset NAME | --config FILE [--heavy] [--horizon H] [--json]`: the team's potential.

The exact centralised, fully observable optimum of the scenario and team (core.potential.exact): the
most any policy of this team can score under the evaluation protocol, since it sees every house
and assigns every agent. Beyond the solver's budget, the look-ahead heuristic, labelled so (no
bound). Also how often the optimum puts two or more agents on one house, by the house's worst
demand level: exact for the first decision (both starts), simulated over `--trials` episodes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from core.evaluation.evaluate import EvalConfig, potential_report
from core.experiments.configs import build_config


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("potential", help="the team's potential: the exact centralised full-information optimum",
                       description=__doc__.split("\n\n")[1])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--preset", help="a named preset, e.g. fig4-nh1")
    src.add_argument("--config", type=Path, help="JSON file with a TrainConfig (its scenario and team)")
    p.add_argument("--heavy", action="store_true", help="heavy initial demands (>= 3), as in Fig. 6")
    p.add_argument("--horizon", type=int, help="steps per episode (default: the scenario's)")
    p.add_argument("--trials", type=int, default=2000, help="simulated episodes (default 2000)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    try:
        config = json.loads(args.config.read_text()) if args.config else None
    except (OSError, ValueError) as e:
        print(f"htlab potential: --config: {e}", file=sys.stderr)
        return 2
    cfg = build_config(args.preset, config)
    ec = EvalConfig(trials=args.trials, heavy=args.heavy, horizon=args.horizon).validate(cfg.scenario)
    out = {"preset": cfg.preset, "scenario": cfg.scenario.name, "team": cfg.team.name,
           "houses": cfg.scenario.houses, "agents": cfg.team.n, **potential_report(cfg.scenario, cfg.team, ec)}
    print(json.dumps(out, indent=2) if args.json else text(out))
    return 0


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def text(r: dict) -> str:
    sim, rnd = r["simulated"], r["random"]
    what = (f"exact: the centralised full-information optimum, {r['states']} joint states x "
            f"{r['joint_actions']} joint actions" if r["method"] == "exact" else
            f"heuristic ({r['search']} look-ahead of {r['window']} steps on the true state; {r['note']})")
    lines = [f"potential of {r['preset'] or r['team'] or 'the team'} ({r['scenario'] or 'scenario'}: {r['houses']} "
             f"houses, {r['agents']} agents, horizon {r['horizon']}, {r['start']} start)",
             f"  method    {what}",
             f"  value     {r['value']:.4f}" + ("" if r["method"] != "exact" else
                                                f"   (its simulation over {r['trials']} trials: {sim['mean']:.3f} "
                                                f"[{sim['ci95'][0]:.3f}, {sim['ci95'][1]:.3f}])"),
             f"  random    {rnd['mean']:.4f} on the same trials",
             f"  seconds   {r['seconds']:.2f}" + (" to solve" if r["method"] == "exact" else " to simulate")
             + (" (cached)" if r.get("cached") else ""),
             "  two or more agents on one house:"]
    starts = r.get("starts") or {r["start"]: {"shared_first": r["shared_first"],
                                              "shared_first_by_level": r["shared_first_by_level"]}}
    levels = len(r["shared_episode_by_level"])
    lines.append(f"    {'':<34}{'any house':>10}" + "".join(f"{'level ' + str(lv):>9}" for lv in range(levels)))
    for name, s in starts.items():
        how = "exact" if r["method"] == "exact" else "simulated"
        lines.append(f"    {'first decision, ' + name + ' (' + how + ')':<34}{_pct(s['shared_first']):>10}"
                     + "".join(f"{_pct(x):>9}" for x in s["shared_first_by_level"]))
    lines.append(f"    {'every decision, ' + r['start'] + ' (sim.)':<34}{_pct(r['shared_episode']):>10}"
                 + "".join(f"{_pct(x):>9}" for x in r["shared_episode_by_level"]))
    lines.append("    (by level: of the decisions where a house's worst demand is at that level, the share "
                 "with two or more agents there)")
    return "\n".join(lines)


def potential_line(p: dict) -> str:
    """One line under `htlab evaluate`'s table: what the optimum row is."""
    if p["method"] == "exact":
        return (f"optimum: exact centralised full-information optimum, {p['value']:.3f} from the {p['start']} start "
                f"({p['states']} states, solved in {p['seconds']:.2f} s); it shares a house in "
                f"{_pct(p['shared_first'])} of first decisions. 'of potential': the share of the way from random "
                "to it on the same trials")
    return (f"optimum: a heuristic ({p['search']} look-ahead on the true state, {p['note']}), {p['value']:.3f}; "
            "'of potential': the share of the way from random to it on the same trials")


def planner_line(p: dict) -> str:
    """One line under `htlab evaluate`'s table: what the planner row is (beside the optimum, which knows the state)."""
    how = ("QMDP on the exact optimum's Q-values" if p["method"] == "exact" else
           f"heuristic: {p['search']} look-ahead of {p['window']} steps from its own belief, {p['note']}")
    return (f"planner: {p['knows']} ({how}; each agent alone). 'of planner': the share of the way from random "
            "to it on the same trials")
