"""Read latency of `htlab serve` under load: N concurrent clients read runs, curves and CSVs
while two training jobs write.

    python -m bench.load [--clients 50] [--requests 40] [--workers 2] [--json]
    python -m bench.load --url http://127.0.0.1:8000 [--token T]   # against a running server

Without --url it starts its own `htlab serve` on a free loopback port with a temporary
database, trains one small evaluated run (the finished run everyone reads), then starts two
long training jobs (the writers) and lets the clients loose. Each client is a thread with
its own keep-alive connection that cycles through the request mix below, polling the live
runs' curves with ?after= like the dashboard does. It prints p50 / p99 / max latency per
request kind and overall, the throughput, and every failure (any status but 200, any
transport error, any "database is locked"). The numbers go in docs/reliability.md; the
test (tests/reliability/test_load.py) asserts only that nothing failed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

# Episodes without gradient updates (what is read and written is the same; the jobs just go faster),
# so the writers write curve points as fast as the machine allows.
WRITER = {"learner": {"learning_starts": 1_000_000, "buffer_size": 2000, "hidden": [16]}}
KINDS = ("runs", "run", "curve", "curve.csv", "evaluation.csv", "live-curve", "job", "compare.csv", "health")


@dataclass
class Workload:
    done_run: int  # a finished, evaluated run
    live_runs: list[int]  # runs the writer jobs are training
    live_jobs: list[int]


@dataclass
class LoadResult:
    latencies: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k in KINDS})
    failures: list[str] = field(default_factory=list)
    wall: float = 0.0

    @property
    def count(self) -> int:
        return sum(len(v) for v in self.latencies.values())

    def summary(self) -> dict:
        out = {k: stats(v) for k, v in self.latencies.items() if v}
        out["all"] = stats([x for v in self.latencies.values() for x in v])
        return {"requests": self.count, "failures": len(self.failures), "wall_s": round(self.wall, 2),
                "throughput_rps": round(self.count / self.wall, 1) if self.wall else None, "latency_ms": out}


def percentile(xs: list[float], q: float) -> float:
    """Nearest-rank percentile (q in 0..100)."""
    s = sorted(xs)
    if not s:
        return float("nan")
    k = max(0, min(len(s) - 1, int(round(q / 100 * len(s) + 0.5)) - 1))
    return s[k]


def stats(xs: list[float]) -> dict:
    ms = [1000 * x for x in xs]
    return {"n": len(ms), "p50": round(percentile(ms, 50), 1), "p99": round(percentile(ms, 99), 1),
            "max": round(max(ms), 1)}


def _ok(r: httpx.Response) -> dict:
    if r.status_code >= 400:
        raise RuntimeError(f"{r.request.method} {r.request.url.path}: {r.status_code} {r.text[:300]}")
    return r.json()


def _wait(fn, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while True:
        v = fn()
        if v:
            return v
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.2)


def prepare(c: httpx.Client, done_episodes: int = 160, writer_episodes: int = 100_000,
            preset: str = "fig4-nh1", trials: int = 200) -> Workload:
    """One finished evaluated run to read, then two long writer jobs, both running on return."""
    body = {"kind": "train", "preset": preset, "episodes": done_episodes, "num_envs": 8, "config": WRITER,
            "label": "load-done", "evaluation": {"trials": trials}}
    done = _ok(c.post("/api/jobs", json=body))
    _wait(lambda: c.get(f"/api/jobs/{done['id']}").json()["status"] == "succeeded", 120, "the first run")
    writers = []
    for i in range(2):
        writers.append(_ok(c.post("/api/jobs", json={
            "kind": "train", "preset": preset, "episodes": writer_episodes, "num_envs": 8, "config": WRITER,
            "label": f"load-writer{i}", "seed": i, "checkpoint_every": 10_000})))

    def both_writing():
        js = [c.get(f"/api/jobs/{j['id']}").json() for j in writers]
        return all(j["status"] == "running" and j["episodes_done"] > 0 for j in js)

    _wait(both_writing, 120, "both writer jobs to write")
    return Workload(done["run_id"], [j["run_id"] for j in writers], [j["id"] for j in writers])


def _paths(w: Workload, client: int, i: int, after: dict[int, int]) -> tuple[str, str]:
    d = w.done_run
    kind = KINDS[(client + i) % len(KINDS)]
    live = w.live_runs[(client + i) % len(w.live_runs)]
    path = {"runs": "/api/runs?limit=50", "run": f"/api/runs/{d}", "curve": f"/api/runs/{d}/curve",
            "curve.csv": f"/api/runs/{d}/curve.csv", "evaluation.csv": f"/api/runs/{d}/evaluation.csv",
            "live-curve": f"/api/runs/{live}/curve?after={after.get(live, -1)}&limit=500",
            "job": f"/api/jobs/{w.live_jobs[client % len(w.live_jobs)]}", "compare.csv": f"/api/compare.csv?runs={d}",
            "health": "/api/health"}[kind]
    return kind, path


def run_load(base_url: str, w: Workload, clients: int = 50, requests: int = 40, token: str | None = None,
             timeout: float = 30.0) -> LoadResult:
    """`clients` threads, each sending `requests` requests of the mix on its own connection."""
    res = LoadResult()
    lock = threading.Lock()
    start = threading.Barrier(clients + 1)
    headers = {"Authorization": f"Bearer {token}"} if token else {}

    def client(n: int) -> None:
        after: dict[int, int] = {}
        mine: dict[str, list[float]] = {k: [] for k in KINDS}
        bad: list[str] = []
        with httpx.Client(base_url=base_url, timeout=timeout, headers=headers) as c:
            start.wait()
            for i in range(requests):
                kind, path = _paths(w, n, i, after)
                t0 = time.perf_counter()
                try:
                    r = c.get(path)
                    text = r.text
                except httpx.HTTPError as e:
                    bad.append(f"GET {path}: {type(e).__name__}: {e}")
                    continue
                mine[kind].append(time.perf_counter() - t0)
                if r.status_code != 200:
                    bad.append(f"GET {path}: {r.status_code} {text[:200]}")
                elif "database is locked" in text:
                    bad.append(f"GET {path}: 200 but the body says the database is locked")
                elif kind == "live-curve":
                    last = r.json().get("last_episode")
                    live = int(path.split("/")[3])
                    if last is not None:
                        after[live] = last
        with lock:
            for k, v in mine.items():
                res.latencies[k].extend(v)
            res.failures.extend(bad)

    threads = [threading.Thread(target=client, args=(n,), name=f"load-client-{n}") for n in range(clients)]
    for t in threads:
        t.start()
    start.wait()
    t0 = time.perf_counter()
    for t in threads:
        t.join()
    res.wall = time.perf_counter() - t0
    return res


# ---------------------------------------------------------------------------- a server of our own
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def own_server(workers: int, token: str | None = None):
    """`htlab serve` on a free loopback port with a temporary database; stopped (SIGINT) on exit."""
    with tempfile.TemporaryDirectory(prefix="htlab-load-") as tmp:
        port = free_port()
        cmd = [sys.executable, "-m", "server.cli", "serve", "--port", str(port), "--db", str(Path(tmp) / "h.sqlite"),
               "--workers", str(workers), "--log-level", "warning"]
        env = dict(os.environ)
        if token:
            env["HTLAB_TOKEN"] = token
        log = open(Path(tmp) / "serve.log", "wb")  # noqa: SIM115 - closed below
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        url = f"http://127.0.0.1:{port}"
        try:
            with httpx.Client(base_url=url, timeout=5, headers={"Authorization": f"Bearer {token}"} if token else {}
                              ) as c:
                def up():
                    if proc.poll() is not None:
                        raise RuntimeError(f"htlab serve exited with {proc.returncode}")
                    with contextlib.suppress(httpx.TransportError):
                        h = c.get("/api/health").json()
                        return h.get("executor") and all(x["alive"] for x in h["executor"]["workers"])
                    return False

                _wait(up, 120, "htlab serve")
            yield url, Path(tmp) / "serve.log"
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(60)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(10)
            log.close()


def report(summary: dict, clients: int, workers: int) -> str:
    lat = summary["latency_ms"]
    lines = [f"htlab load: {clients} clients, {summary['requests']} GET requests in {summary['wall_s']} s "
             f"({summary['throughput_rps']} req/s) while 2 training jobs write; {workers} workers; "
             f"{os.cpu_count()} CPUs, {platform.platform()}",
             f"{'request':<16}{'n':>6}{'p50 ms':>10}{'p99 ms':>10}{'max ms':>10}"]
    for k in (*KINDS, "all"):
        if k in lat:
            s = lat[k]
            lines.append(f"{k:<16}{s['n']:>6}{s['p50']:>10}{s['p99']:>10}{s['max']:>10}")
    lines.append(f"failures: {summary['failures']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.load", description=__doc__.split("\n\n")[0])
    p.add_argument("--url", help="a running htlab serve (default: start one with a temporary database)")
    p.add_argument("--token", default=os.environ.get("HTLAB_TOKEN"), help="API token (default $HTLAB_TOKEN)")
    p.add_argument("--clients", type=int, default=50)
    p.add_argument("--requests", type=int, default=40, help="requests per client (default 40)")
    p.add_argument("--workers", type=int, default=2, help="workers of the server started here (default 2)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    ctx = contextlib.nullcontext((args.url, None)) if args.url else own_server(args.workers, args.token)
    with ctx as (url, _log):
        headers = {"Authorization": f"Bearer {args.token}"} if args.token else {}
        with httpx.Client(base_url=url, timeout=30, headers=headers) as c:
            w = prepare(c)
            try:
                res = run_load(url, w, args.clients, args.requests, args.token)
            finally:
                for j in w.live_jobs:
                    c.post(f"/api/jobs/{j}/cancel")
    summary = {**res.summary(), "clients": args.clients, "workers": args.workers, "cpus": os.cpu_count(),
               "failure_samples": res.failures[:10]}
    print(json.dumps(summary) if args.json else report(summary, args.clients, args.workers))
    return 1 if res.failures else 0


if __name__ == "__main__":
    sys.exit(main())
