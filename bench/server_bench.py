"""The server's sections of `htlab bench` (issue 23, item 4), opt-in (`--only load,fig4a`): each starts its own
`htlab serve` with a temporary database and takes minutes.

load    50 clients read jobs, runs, curves, Compare and CSVs for 40 s (bench/load.py) while a study keeps every
        worker busy (one worker per CPU); throughput, latency per request kind, failures, and whether every
        job finished.
fig4a   the wall time of the full Fig. 4a study launched through the server (POST /api/jobs, as the Studies page
        does, until the job succeeded) against `htlab reproduce --full --only fig4a` on the same workers, and a
        projection of both to 16 cores from the stacking curve: the cut `sizing.local_pieces` makes for 16
        workers, its estimated wall time (`sizing.makespan` of `sizing.piece_cost`, the measured
        `STACKING_CURVE`) over the estimate for the workers measured, times the measured wall time.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

from bench import load as load_mod

FIG4A = {"kind": "study", "study": "fig4a", "quick": False}


def load(workers: int | None = None, clients: int = 50, seconds: float = 40.0) -> dict:
    workers = workers or load_mod.cpus()
    with load_mod.own_server(workers) as (url, _log):
        return load_mod.measure(url, clients=clients, seconds=seconds, busy="all", workers=workers)


def estimate(workers: int, quick: bool = False) -> float:
    """Fig. 4a's estimated training wall time on `workers` processes (in units of one agent-step alone)."""
    from core.studies import catalog
    from server.executors import sizing

    plan = catalog.plan("fig4a", quick)
    cut = sizing.local_pieces(plan.groups, workers)
    return sizing.makespan([sizing.piece_cost(p) for _, p in cut], workers)


def fig4a(workers: int | None = None, quick: bool = False, project_to: int = 16) -> dict:
    """Reproduce's wall time, then the server's, for the same study on the same number of workers."""
    workers = workers or load_mod.cpus()
    size = "--quick" if quick else "--full"
    with tempfile.TemporaryDirectory(prefix="htlab-fig4a-") as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "server.cli", "reproduce", size, "--only", "fig4a", "--workers",
                        str(workers), "--out", str(Path(tmp) / "out")], check=True, stdout=subprocess.DEVNULL)
        reproduce_s = time.perf_counter() - t0
    with load_mod.own_server(workers) as (url, _log), httpx.Client(base_url=url, timeout=30) as c:
        t0 = time.perf_counter()
        job = c.post("/api/jobs", json={**FIG4A, "quick": quick})
        job.raise_for_status()
        done = load_mod._finished(c, job.json()["id"], 24 * 3600)
        server_s = time.perf_counter() - t0
        if done["status"] != "succeeded":
            raise RuntimeError(f"the fig4a study job {done['status']}: {done['error']}")
        pieces = done["result"].get("local", {})
    ratio = estimate(project_to, quick) / estimate(workers, quick)
    return {"study": "fig4a", "size": "quick" if quick else "full", "workers": workers,
            "reproduce_s": round(reproduce_s, 1), "server_s": round(server_s, 1),
            "server_vs_reproduce": round(server_s / reproduce_s, 3),
            "pieces": pieces.get("pieces"), "workers_used": pieces.get("workers"),
            "projection": {"workers": project_to, "estimate_ratio": round(ratio, 4),
                           "reproduce_s": round(reproduce_s * ratio, 1), "server_s": round(server_s * ratio, 1)}}


def table(r: dict) -> list[str]:
    out = []
    if "load" in r:
        out += ["", *load_mod.report(r["load"], r["load"]["clients"], r["load"]["workers"]).splitlines(),
                f"every job finished: {r['load']['every_job_finished']}"]
    if "fig4a" in r:
        f = r["fig4a"]
        p = f["projection"]
        out += ["", f"fig4a ({f['size']}) on {f['workers']} workers: htlab reproduce {f['reproduce_s']:.1f} s, "
                    f"through the server {f['server_s']:.1f} s ({f['server_vs_reproduce']:.2f}x; "
                    f"{f['pieces']} pieces on {f['workers_used']} workers)",
                f"  projected to {p['workers']} cores from the stacking curve (x{p['estimate_ratio']:.3f}): "
                f"reproduce {p['reproduce_s']:.1f} s, server {p['server_s']:.1f} s"]
    return out
