"""The design search's tables as CSV rows (one definition for GET /api/searches/{id}/*.csv and
`htlab search`); server/csvout.py writes them."""

from __future__ import annotations

ATTRS = ("fire", "rescue", "sensing", "comm")
RANKED = ["rank", "label", "agents", "potential", "method", "planner_rank", "planner", "planner_ci95_low",
          "planner_ci95_high", "planner_method", "cost", "selected", "stage", "score", "score_ci95_low",
          "score_ci95_high", "failure_rate", "failure_ci95_low", "failure_ci95_high", "seeds", "episodes",
          "rung_scores", "run_ids"]
SCATTER = ["rank", "label", "potential", "planner_rank", "planner", "score", "score_ci95_low", "score_ci95_high",
           "selected", "spearman", "p_value", "spearman_planner", "p_value_planner", "seeds", "episodes"]
PARETO = ["rank", "label", "score", "failure_rate", "cost", "pareto", "selected"]


def _pair(row: dict, key: str) -> dict:
    v = row.get(key) or [None, None]
    return {f"{key}_low": v[0], f"{key}_high": v[1]}


def ranked(res: dict) -> list[dict]:
    """Every composition ranked by potential, with its rank by planner score; agents as fire/rescue/sensing/comm."""
    out = []
    for r in res["ranked"]:
        agents = " ".join("/".join(str(a[k]) for k in ATTRS) for a in r["agents"])
        out.append({**r, "agents": agents, **_pair(r, "score_ci95"), **_pair(r, "failure_ci95"),
                    **_pair(r, "planner_ci95"),
                    "rung_scores": " ".join(f"{x:.6g}" for x in r["rung_scores"]),
                    "run_ids": " ".join(str(i) for ids in r["run_ids"] for i in ids)})
    return out


def scatter(res: dict) -> list[dict]:
    sc = res["scatter"]
    return [{**p, **_pair(p, "score_ci95"), "spearman": sc["spearman"], "p_value": sc["p_value"],
             "spearman_planner": sc.get("spearman_planner"), "p_value_planner": sc.get("p_value_planner"),
             "seeds": sc["seeds"], "episodes": sc["episodes"]} for p in sc["points"]]


def pareto(res: dict) -> list[dict]:
    return list(res["scatter"]["points"])


TABLES = {"ranked": (ranked, RANKED), "scatter": (scatter, SCATTER), "pareto": (pareto, PARETO)}
