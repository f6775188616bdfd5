"""Read latency of `htlab serve` under load: N concurrent clients read jobs, runs, curves, Compare and CSVs
while jobs keep the server's workers busy writing.

    python -m bench.load [--seconds 40 | --requests 40] [--clients 50] [--workers N] [--busy all|2] [--json]
    python -m bench.load --url http://127.0.0.1:8000 [--token T]   # against a running server

Without --url it starts its own `htlab serve` on a free loopback port with a temporary database and
`--workers` workers (default one per CPU). It trains three small evaluated runs (what everyone reads;
Compare compares them), then starts the writers: with `--busy all` (the default) one study job of one run
per worker, which the local executor spreads over every worker (server/executors/farm.py), each run long
enough to outlast the load (episodes calibrated on the first run's rate); with `--busy 2` two training
jobs as before issue 23. Then the clients: each a thread with its own keep-alive connection cycling through
the mix below, polling the live runs' curves with ?after= and, like the dashboard (frontend/js/api.js),
sending back the ETag of what it read (If-None-Match: a finished run is a 304; `--no-validators` sends
none), and accepting gzip. Afterwards the writers are waited for (every job must finish) unless they are
the open-ended `--busy 2` ones, which are cancelled. It prints p50 / p99 / max latency per request kind and
overall, the throughput, how many answers were 304, every failure (any status but 200 / 304, a transport
error, "database is locked") and the writers' outcome. `htlab bench --only load` runs it with 50 clients
for 40 s; docs/performance.md has the figures. The test (tests/reliability/test_load.py) asserts only that
nothing failed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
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
KINDS = ("jobs", "job", "runs", "run", "curve", "live-curve", "compare", "curve.csv", "evaluation.csv",
         "compare.csv", "health")
FINAL = ("succeeded", "failed", "cancelled")


def cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


@dataclass
class Workload:
    done_run: int  # a finished, evaluated run
    live_runs: list[int]  # runs the writer jobs are training
    live_jobs: list[int]
    compared: list[int] = field(default_factory=list)  # finished runs Compare compares
    finite: bool = False  # the writers end by themselves (busy "all"): wait for them, never cancel


@dataclass
class LoadResult:
    latencies: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k in KINDS})
    failures: list[str] = field(default_factory=list)
    not_modified: int = 0
    wall: float = 0.0

    @property
    def count(self) -> int:
        return sum(len(v) for v in self.latencies.values())

    def summary(self) -> dict:
        out = {k: stats(v) for k, v in self.latencies.items() if v}
        out["all"] = stats([x for v in self.latencies.values() for x in v])
        return {"requests": self.count, "failures": len(self.failures), "not_modified": self.not_modified,
                "wall_s": round(self.wall, 2),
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


def _finished(c: httpx.Client, job_id: int, timeout: float) -> dict:
    return _wait(lambda: (j := c.get(f"/api/jobs/{job_id}").json())["status"] in FINAL and j, timeout,
                 f"job {job_id}")


def _seconds(job: dict) -> float:
    from datetime import datetime

    return (datetime.fromisoformat(job["finished_at"]) - datetime.fromisoformat(job["started_at"])).total_seconds()


def prepare(c: httpx.Client, done_episodes: int = 160, writer_episodes: int = 100_000,
            preset: str = "fig4-nh1", trials: int = 200, busy: str = "2", workers: int = 2,
            lasting: float = 0.0) -> Workload:
    """Three finished evaluated runs to read (the first the `done_run`), then the writers, running on
    return. busy "2": two long training jobs (open-ended: cancelled after the load); busy "all": one study of
    one run per worker, each trained for about `lasting` seconds (from the first run's rate), that ends."""
    done = []
    for s in range(3):
        body = {"kind": "train", "preset": preset, "episodes": done_episodes, "num_envs": 8, "config": WRITER,
                "label": f"load-done{s}", "seed": s, "evaluation": {"trials": trials}}
        done.append(_ok(c.post("/api/jobs", json=body)))
    finished = [_finished(c, j["id"], 300) for j in done]
    if any(j["status"] != "succeeded" for j in finished):
        raise RuntimeError(f"the runs to read did not train: {[j['error'] for j in finished]}")
    if busy == "all":
        # episodes per second of one run on one worker, timed on one not evaluated (as the study's are not)
        probe = _ok(c.post("/api/jobs", json={"kind": "train", "preset": preset, "episodes": done_episodes,
                                              "num_envs": 8, "config": WRITER, "label": "load-rate"}))
        rate = done_episodes / max(0.1, _seconds(_finished(c, probe["id"], 300)))
        episodes = min(100_000, max(200, math.ceil(rate * lasting / 8) * 8))
        study = _ok(c.post("/api/jobs", json={
            "kind": "study", "name": "load-busy", "checkpoint_every": max(8, episodes // 4),
            "configs": [{"preset": preset, "episodes": episodes, "num_envs": 8, "config": WRITER, "seed": 100 + k,
                         "label": f"load-busy{k}"} for k in range(workers)]}))
        writers = [study]
    else:
        writers = [_ok(c.post("/api/jobs", json={
            "kind": "train", "preset": preset, "episodes": writer_episodes, "num_envs": 8, "config": WRITER,
            "label": f"load-writer{i}", "seed": i, "checkpoint_every": 10_000})) for i in range(2)]

    def writing():
        js = [c.get(f"/api/jobs/{j['id']}").json() for j in writers]
        return all(j["status"] == "running" and j["episodes_done"] > 0 for j in js) and js

    js = _wait(writing, 300, "the writers to write")
    return Workload(finished[0]["run_id"], [r for j in js for r in j["run_ids"]], [j["id"] for j in writers],
                    [j["run_id"] for j in finished], finite=busy == "all")


def _paths(w: Workload, client: int, i: int, after: dict[int, int]) -> tuple[str, str]:
    d = w.done_run
    kind = KINDS[(client + i) % len(KINDS)]
    live = w.live_runs[(client + i) % len(w.live_runs)]
    compared = ",".join(map(str, w.compared or [d]))
    path = {"jobs": "/api/jobs?limit=20", "job": f"/api/jobs/{w.live_jobs[client % len(w.live_jobs)]}",
            "runs": "/api/runs?limit=50", "run": f"/api/runs/{d}", "curve": f"/api/runs/{d}/curve",
            "live-curve": f"/api/runs/{live}/curve?after={after.get(live, -1)}&limit=500",
            "compare": f"/api/compare?runs={compared}", "curve.csv": f"/api/runs/{d}/curve.csv",
            "evaluation.csv": f"/api/runs/{d}/evaluation.csv", "compare.csv": f"/api/compare.csv?runs={compared}",
            "health": "/api/health"}[kind]
    return kind, path


def run_load(base_url: str, w: Workload, clients: int = 50, requests: int = 40, token: str | None = None,
             timeout: float = 30.0, seconds: float | None = None, validators: bool = True) -> LoadResult:
    """`clients` threads, each sending `requests` requests of the mix on its own connection, or as many as
    it can for `seconds`; with `validators`, each sends back the ETags it got, as the dashboard does."""
    res = LoadResult()
    lock = threading.Lock()
    start = threading.Barrier(clients + 1)
    headers = {"Authorization": f"Bearer {token}"} if token else {}

    def client(n: int) -> None:
        after: dict[int, int] = {}
        tags: dict[str, str] = {}
        mine: dict[str, list[float]] = {k: [] for k in KINDS}
        bad: list[str] = []
        cached = 0
        with httpx.Client(base_url=base_url, timeout=timeout, headers=headers) as c:
            start.wait()
            until = time.perf_counter() + (seconds or 0)
            i = 0
            while (i < requests) if seconds is None else (time.perf_counter() < until):
                kind, path = _paths(w, n, i, after)
                i += 1
                sent = {"If-None-Match": tags[path]} if validators and path in tags else {}
                t0 = time.perf_counter()
                try:
                    r = c.get(path, headers=sent)
                    text = r.text
                except httpx.HTTPError as e:
                    bad.append(f"GET {path}: {type(e).__name__}: {e}")
                    continue
                mine[kind].append(time.perf_counter() - t0)
                if r.status_code == 304 and sent:
                    cached += 1
                elif r.status_code != 200:
                    bad.append(f"GET {path}: {r.status_code} {text[:200]}")
                elif "database is locked" in text:
                    bad.append(f"GET {path}: 200 but the body says the database is locked")
                else:
                    if r.headers.get("etag"):
                        tags[path] = r.headers["etag"]
                    if kind == "live-curve":
                        last = r.json().get("last_episode")
                        live = int(path.split("/")[3])
                        if last is not None:
                            after[live] = last
        with lock:
            for k, v in mine.items():
                res.latencies[k].extend(v)
            res.failures.extend(bad)
            res.not_modified += cached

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
def own_server(workers: int, token: str | None = None, executor: str = "local"):
    """`htlab serve` on a free loopback port with a temporary database; stopped (SIGINT) on exit."""
    with tempfile.TemporaryDirectory(prefix="htlab-load-") as tmp:
        port = free_port()
        cmd = [sys.executable, "-m", "server.cli", "serve", "--port", str(port), "--db", str(Path(tmp) / "h.sqlite"),
               "--workers", str(workers), "--log-level", "warning", "--executor", executor]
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


def measure(url: str, *, clients: int = 50, seconds: float | None = 40.0, requests: int = 40, busy: str = "all",
            workers: int = 2, token: str | None = None, validators: bool = True, margin: float = 30.0) -> dict:
    """The whole measurement against `url`: prepare, load, then the writers' end. One summary dict. The
    writers' study is sized to last `margin` seconds beyond the load (from the first run's rate)."""
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    with httpx.Client(base_url=url, timeout=30, headers=headers) as c:
        w = prepare(c, busy=busy, workers=workers, lasting=(seconds or 40.0) + margin)
        try:
            res = run_load(url, w, clients, requests, token, seconds=seconds, validators=validators)
        finally:
            if not w.finite:
                for j in w.live_jobs:
                    c.post(f"/api/jobs/{j}/cancel")
        ended = [_finished(c, j, 3600) for j in w.live_jobs]
    writers = [{"job": j["id"], "kind": j["kind"], "status": j["status"], "episodes": j["episodes_total"],
                "seconds": _seconds(j) if j["started_at"] and j["finished_at"] else None} for j in ended]
    return {**res.summary(), "clients": clients, "workers": workers, "busy": busy, "validators": validators,
            "cpus": cpus(), "writers": writers, "every_job_finished": w.finite and all(
                j["status"] == "succeeded" for j in ended), "failure_samples": res.failures[:10]}


def report(summary: dict, clients: int, workers: int) -> str:
    lat = summary["latency_ms"]
    busy = summary.get("busy", "2")
    what = (f"while a study keeps all {workers} workers busy" if busy == "all"
            else "while 2 training jobs write")
    lines = [f"htlab load: {clients} clients, {summary['requests']} GET requests in {summary['wall_s']} s "
             f"({summary['throughput_rps']} req/s; {summary.get('not_modified', 0)} answered 304) {what}; "
             f"{workers} workers; {os.cpu_count()} CPUs, {platform.platform()}",
             f"{'request':<16}{'n':>6}{'p50 ms':>10}{'p99 ms':>10}{'max ms':>10}"]
    for k in (*KINDS, "all"):
        if k in lat:
            s = lat[k]
            lines.append(f"{k:<16}{s['n']:>6}{s['p50']:>10}{s['p99']:>10}{s['max']:>10}")
    lines.append(f"failures: {summary['failures']}")
    for wr in summary.get("writers", []):
        lines.append(f"writer job {wr['job']} ({wr['kind']}, {wr['episodes']} episodes): {wr['status']}"
                     + (f" in {wr['seconds']:.0f} s" if wr.get("seconds") else ""))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.load", description=__doc__.split("\n\n")[0])
    p.add_argument("--url", help="a running htlab serve (default: start one with a temporary database)")
    p.add_argument("--token", default=os.environ.get("HTLAB_TOKEN"), help="API token (default $HTLAB_TOKEN)")
    p.add_argument("--clients", type=int, default=50)
    p.add_argument("--seconds", type=float, default=None, help="each client reads for this long (default: "
                                                               "--requests requests each)")
    p.add_argument("--requests", type=int, default=40, help="requests per client without --seconds (default 40)")
    p.add_argument("--workers", type=int, default=cpus(), help="workers of the server started here (default one "
                                                               "per CPU)")
    p.add_argument("--busy", choices=["all", "2"], default="all",
                   help="all: a study of one run per worker that ends after the load (default); 2: two long "
                        "training jobs, cancelled after it")
    p.add_argument("--no-validators", action="store_true", help="never send If-None-Match (no 304s)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    ctx = contextlib.nullcontext((args.url, None)) if args.url else own_server(args.workers, args.token)
    with ctx as (url, _log):
        summary = measure(url, clients=args.clients, seconds=args.seconds, requests=args.requests, busy=args.busy,
                          workers=args.workers, token=args.token, validators=not args.no_validators)
    print(json.dumps(summary) if args.json else report(summary, args.clients, args.workers))
    return 1 if summary["failures"] or (args.busy == "all" and not summary["every_job_finished"]) else 0


if __name__ == "__main__":
    sys.exit(main())
