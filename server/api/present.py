"""Storage rows to API JSON: ISO timestamps, derived fields (elapsed, eta), no server paths."""

from __future__ import annotations

import math
import time
from datetime import UTC, datetime

from core.stats import rolling


def iso(t: float | None) -> str | None:
    if t is None:
        return None
    return datetime.fromtimestamp(t, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def job_public(j: dict, now: float | None = None) -> dict:
    now = time.time() if now is None else now
    started, finished = j["started_at"], j["finished_at"]
    elapsed = ((finished or now) - started) if started is not None and j["status"] != "queued" else None
    eta = None
    p, p0 = j["progress"], j["progress_start"]
    if j["status"] == "running" and elapsed is not None and p > p0 + 1e-9:
        eta = max(0.0, elapsed * (1.0 - p) / (p - p0))
    run_ids = list(j["run_ids"])
    return {
        "id": j["id"], "kind": j["kind"], "status": j["status"], "progress": j["progress"], "phase": j["phase"],
        "episodes_done": j["episodes_done"], "episodes_total": j["episodes_total"], "elapsed": elapsed, "eta": eta,
        "run_id": run_ids[0] if len(run_ids) == 1 else None, "run_ids": run_ids, "result": _result(j),
        "error": j["error"], "note": j["note"], "pid": j["pid"] if j["status"] == "running" else None,
        "attempts": j["attempts"], "cancel_requested": j["cancel_requested"] is not None, "request": j["request"],
        "created_at": iso(j["created_at"]), "started_at": iso(started), "finished_at": iso(finished),
    }


def _result(j: dict) -> dict:
    """The job's result; a potential job's is exactly what POST /api/potential answers (its response model)."""
    if j["kind"] == "potential" and j["status"] == "succeeded" and j["result"]:
        from .schemas.potential import PotentialPublic

        return PotentialPublic.model_validate(j["result"]).model_dump(mode="json")
    return j["result"]


def run_public(r: dict) -> dict:
    total = max(1, r["episodes_total"])
    return {
        "id": r["id"], "job_id": r["job_id"], "label": r["label"], "preset": r["preset"], "tags": r["tags"],
        "seed": r["seed"], "status": r["status"], "episodes_done": r["episodes_done"],
        "episodes_total": r["episodes_total"], "progress": min(1.0, r["episodes_done"] / total),
        "code_version": r["code_version"], "checkpoint_episode": r["checkpoint_episode"], "summary": r["summary"],
        "error": r["error"], "created_at": iso(r["created_at"]), "updated_at": iso(r["updated_at"]),
    }


def team_text(agents: list[dict]) -> str:
    """'3 agents · F 1·3·2 · R 1·2·3', sensing and comm only where some agent differs from 2, '· 1 noisy'."""
    col = {k: "·".join(str(a[k]) for a in agents) for k in ("fire", "rescue", "sensing", "comm")}
    bits = [f"{len(agents)} agent{'s' if len(agents) != 1 else ''}", f"F {col['fire']}", f"R {col['rescue']}"]
    bits += [f"{k[0].upper()} {col[k]}" for k in ("sensing", "comm") if any(a[k] != 2 for a in agents)]
    noisy = sum(a["theta"] is not None for a in agents)
    return " · ".join(bits + ([f"{noisy} noisy"] if noisy else []))


def scenario_text(s: dict) -> str:
    """'3 houses (2 aux) · T 30 · heavy · event @5 · deadline 20', as the runs table showed it."""
    aux = f" ({s['auxiliary']} aux)" if s["auxiliary"] else ""
    bits = [f"{s['houses']} houses{aux}", f"T {s['horizon']}"]
    if s["initial"] == "heavy":
        bits.append("heavy")
    if s["sudden_event"]:
        bits.append(f"event @{s['sudden_event']}")
    if s["deadline"]:
        bits.append(f"deadline {s['deadline']}")
    return " · ".join(bits)


def score_brief(summary: dict) -> dict | None:
    if "mean_score" not in summary:
        return None
    return {"eval_id": summary.get("eval_id"), "score": summary["mean_score"], "ci95": summary.get("score_ci95"),
            "failure_rate": summary.get("failure_rate"), "completion_step_mean": summary.get("completion_step_mean"),
            "trials": summary.get("eval_trials"), "potential_fraction": summary.get("potential_fraction"),
            "planner_fraction": summary.get("planner_fraction")}


def run_list_item(r: dict) -> dict:
    """A listed run (storage rows with the SQL-built `brief`, no config): its public fields, its team and
    scenario in short form, its latest evaluation's score."""
    b = r["brief"]
    team, sc = b["team"], b["scenario"]
    return {**run_public(r),
            "team": {"key": team["key"] or "", "name": team["name"] or None, "size": len(team["agents"]),
                     "text": team_text(team["agents"]), "agents": team["agents"]},
            "scenario": {**sc, "rescue": bool(sc["rescue"]), "text": scenario_text(sc)},
            "reward": b["reward"], "evaluation": score_brief(r["summary"])}


def run_facets(f: dict) -> dict:
    return {**f, "teams": [{**t, "text": team_text(t["agents"])} for t in f["teams"]]}


def run_detail(r: dict, evaluations: list[dict]) -> dict:
    return {**run_public(r), "config": r["config"], "evaluations": [
        {"eval_id": e["id"], "job_id": e["job_id"], "protocol": e["protocol"], "team": e["summary"]["team"],
         "created_at": iso(e["created_at"])} for e in evaluations]}


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def curve_points(points: list[dict], window: int, after: int | None) -> list[dict]:
    """Points with trailing rolling mean/std over `window` episodes; `points` may start up to
    window - 1 episodes before `after` (context for the rolling stats) and only later ones are returned."""
    if not points:
        return []
    sm, ss = rolling([p["system_score"] for p in points], window)
    bm, bs = rolling([p["belief_reward"] for p in points], window)
    out = []
    for i, p in enumerate(points):
        if after is not None and p["episode"] <= after:
            continue
        out.append({**p, "system_score_mean": _f(sm[i]), "system_score_std": _f(ss[i]),
                    "belief_reward_mean": _f(bm[i]), "belief_reward_std": _f(bs[i])})
    return out


def align(curves: dict[int, list[dict]]) -> tuple[list[int], dict[int, dict[str, list]]]:
    """Union of episodes; per run, each column on that axis (None where the run has no point)."""
    episodes = sorted({p["episode"] for pts in curves.values() for p in pts})
    index = {e: i for i, e in enumerate(episodes)}
    cols = ("system_score", "system_score_mean", "system_score_std", "belief_reward", "belief_reward_mean",
            "belief_reward_std")
    out = {}
    for rid, pts in curves.items():
        arrs = {c: [None] * len(episodes) for c in cols}
        for p in pts:
            i = index[p["episode"]]
            for c in cols:
                arrs[c][i] = p[c]
        out[rid] = arrs
    return episodes, out


__all__ = ["align", "curve_points", "iso", "job_public", "run_detail", "run_facets", "run_list_item", "run_public",
           "scenario_text", "team_text"]
