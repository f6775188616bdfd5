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
        "run_id": run_ids[0] if len(run_ids) == 1 else None, "run_ids": run_ids, "result": j["result"],
        "error": j["error"], "note": j["note"], "pid": j["pid"] if j["status"] == "running" else None,
        "attempts": j["attempts"], "cancel_requested": j["cancel_requested"] is not None, "request": j["request"],
        "created_at": iso(j["created_at"]), "started_at": iso(started), "finished_at": iso(finished),
    }


def run_public(r: dict) -> dict:
    total = max(1, r["episodes_total"])
    return {
        "id": r["id"], "job_id": r["job_id"], "label": r["label"], "preset": r["preset"], "tags": r["tags"],
        "seed": r["seed"], "status": r["status"], "episodes_done": r["episodes_done"],
        "episodes_total": r["episodes_total"], "progress": min(1.0, r["episodes_done"] / total),
        "code_version": r["code_version"], "checkpoint_episode": r["checkpoint_episode"], "summary": r["summary"],
        "error": r["error"], "created_at": iso(r["created_at"]), "updated_at": iso(r["updated_at"]),
    }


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


__all__ = ["align", "curve_points", "iso", "job_public", "run_detail", "run_public"]
