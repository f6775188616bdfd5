"""The model's tables as JSON-able dicts and as readable text (`htlab model`).

Numbers come from core.model.tables.build_tables, the very arrays the environment
samples from. The tables are built for max(n, 2) agents, so joint capability
runs over 0..kmax with kmax = 5 * max(n, 2) >= 10.
"""

from __future__ import annotations

import numpy as np

from core.model.tables import CORRUPTED, INTACT, LOST, build_tables
from core.spec.specs import CAPABILITY_MAX, ScenarioSpec, to_dict

DEMAND_NAMES = ("fire", "rescue")


def _m(a: np.ndarray) -> list[list[float]]:
    # Rounded to 12 decimals so 1 - 0.8 prints as MADP's 0.2, not 0.19999999999999996.
    return [[round(float(x), 12) for x in row] for row in a]


def observation_labels(scenario: ScenarioSpec) -> list[str]:
    if scenario.observation.model == "flames":
        return ["NoFlames", "Flames"]
    return [f"level {z}" for z in range(scenario.levels)]


def model_json(scenario: ScenarioSpec, n_agents: int) -> dict:
    """Every table of the model: transition (fire, rescue), observation, communication, initial."""
    scenario = scenario.validate()
    t = build_tables(scenario, max(int(n_agents), 2))
    transition: dict[str, list] = {"fire": []}
    for k in range(t.kmax + 1):
        for nb in (False, True):
            transition["fire"].append({"joint_capability": k, "neighbour_burning": nb,
                                       "matrix": _m(t.fire[k, int(nb)])})
    if scenario.rescue:
        transition["rescue"] = [
            {"joint_capability": k, "fire_level": f, "matrix": _m(t.rescue[k, f])}
            for k in range(t.kmax + 1) for f in range(t.levels)
        ]
    labels = observation_labels(scenario)
    observation = {
        DEMAND_NAMES[d]: [{"sensing": s, "matrix": _m(t.obs[d, s]), "outcomes": labels}
                          for s in range(CAPABILITY_MAX + 1)]
        for d in range(scenario.demands)
    }
    communication = [
        {"comm": c, "intact": round(float(t.comm[c, INTACT]), 12), "corrupted": round(float(t.comm[c, CORRUPTED]), 12),
         "lost": round(float(t.comm[c, LOST]), 12)}
        for c in range(CAPABILITY_MAX + 1)
    ]
    initial = {DEMAND_NAMES[d]: [round(float(x), 12) for x in t.initial[d]] for d in range(scenario.demands)}
    return {
        "transition": transition,
        "observation": observation,
        "communication": communication,
        "initial": initial,
        "scenario": to_dict(scenario),
    }


def _fmt(x: float) -> str:
    return "0" if x == 0.0 else "1" if x == 1.0 else f"{x:.3f}"


def _matrix_text(matrix: list[list[float]], row_label: str, col_labels: list[str]) -> list[str]:
    width = max(6, *(len(c) + 1 for c in col_labels))
    head = f"{row_label:>10} " + "".join(f"{c:>{width}}" for c in col_labels)
    lines = [head]
    for i, row in enumerate(matrix):
        lines.append(f"{i:>10} " + "".join(f"{_fmt(x):>{width}}" for x in row))
    return lines


def model_text(scenario: ScenarioSpec, n_agents: int, kmax: int | None = None) -> str:
    """Readable rendering of `model_json`: one block per table, rows = current level."""
    m = model_json(scenario, n_agents)
    sc = scenario.validate()
    L = sc.levels
    nxt = [f"->{j}" for j in range(L)]
    out = [f"Model of scenario {sc.name or '(unnamed)'}: {sc.houses} houses ({sc.auxiliary} auxiliary), "
           f"levels 0..{L - 1}, demands {', '.join(DEMAND_NAMES[: sc.demands])}, horizon {sc.horizon}, "
           f"discount {sc.discount}, channel {sc.comm.channel}, system reward {sc.system_reward}", ""]
    entries = m["transition"]["fire"]
    top = entries[-1]["joint_capability"] if kmax is None else min(kmax, entries[-1]["joint_capability"])
    out.append("Transition, fire: P(next level | level), by joint fire capability k and neighbour burning")
    for e in entries:
        if e["joint_capability"] > top:
            continue
        out.append(f"  k = {e['joint_capability']}, neighbour burning: {'yes' if e['neighbour_burning'] else 'no'}")
        out.extend("  " + x for x in _matrix_text(e["matrix"], "level", nxt))
    if "rescue" in m["transition"]:
        out.append("")
        out.append("Transition, rescue: P(next level | level), by joint rescue capability k and the house's fire level")
        for e in m["transition"]["rescue"]:
            if e["joint_capability"] > top:
                continue
            out.append(f"  k = {e['joint_capability']}, fire level {e['fire_level']}")
            out.extend("  " + x for x in _matrix_text(e["matrix"], "level", nxt))
    out.append("")
    for d, entries_d in m["observation"].items():
        out.append(f"Observation, {d}: P(observation | true level), by the observer's sensing s")
        groups: list[list[dict]] = []  # runs of sensing values with the same matrix, shown once
        for e in entries_d:
            if groups and groups[-1][0]["matrix"] == e["matrix"]:
                groups[-1].append(e)
            else:
                groups.append([e])
        for g in groups:
            lo, hi = g[0]["sensing"], g[-1]["sensing"]
            out.append(f"  sensing {lo}" + (f"..{hi}" if hi != lo else ""))
            out.extend("  " + x for x in _matrix_text(g[0]["matrix"], "level", g[0]["outcomes"]))
    out.append("")
    out.append("Communication: P(message outcome | sender's comm)")
    out.append(f"  {'comm':>6} {'intact':>8} {'corrupted':>10} {'lost':>8}")
    for e in m["communication"]:
        out.append(f"  {e['comm']:>6} {e['intact']:>8.3f} {e['corrupted']:>10.3f} {e['lost']:>8.3f}")
    out.append("")
    out.append(f"Initial level of a regular house ({sc.initial}):")
    for d, row in m["initial"].items():
        out.append(f"  {d:>6}: " + "  ".join(f"P({j})={x:.3f}" for j, x in enumerate(row)))
    return "\n".join(out) + "\n"

