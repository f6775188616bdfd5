"""Helpers of the server tests: `drain()` runs queued jobs in this process exactly as a
worker process would; `wait_for()` polls with a generous timeout; CSV parsing; `RayApp` and
`outcome()` for the Ray executor's tests (everything a job produced, to compare with local)."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from server.api.app import create_app
from server.executors.worker import Worker
from server.settings import Settings
from storage import FINAL, Storage

__all__ = ["FAST", "LocalApp", "RayApp", "Serve", "TestClient", "assert_revalidated", "differences", "drain",
           "free_port", "local_outcome", "num", "outcome", "parse_csv", "pid_alive", "same_results", "study_body",
           "train_body", "wait_for", "wait_gone"]

# A learner small enough that a few dozen episodes train in a second, with gradient updates.
FAST = {"learner": {"learning_starts": 64, "batch_size": 16, "hidden": [16], "buffer_size": 2000}}


def train_body(episodes: int = 16, preset: str = "fig4-nh1", **kw) -> dict:
    return {"kind": "train", "preset": preset, "episodes": episodes, "num_envs": 8, "config": FAST, **kw}


def drain(settings: Settings, max_jobs: int = 20) -> list[str]:
    """Run every queued job to the end in this process; returns their outcomes."""
    w = Worker(settings, f"test:{socket.gethostname()}:{os.getpid()}:0", None)
    out = []
    try:
        while len(out) < max_jobs and (job := w.storage.claim_job(w.worker_id, os.getpid())) is not None:
            out.append(w.run_one(job))
            if w.stopper.reason == "shutdown":
                break
            w.stopper.clear_cancel()
    finally:
        w.storage.close()
    return out


def wait_for(fn, timeout: float = 90.0, interval: float = 0.2, what: str = "condition"):
    """Poll fn() until it returns something truthy (generous timeouts, no timing assertions)."""
    deadline = time.monotonic() + timeout
    while True:
        v = fn()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(interval)


def assert_revalidated(client, *paths: str) -> None:
    """Each path (a finished run's or job's) carries an ETag, and asking again with it is a 304."""
    for path in paths:
        tag = client.get(path).headers["etag"]
        assert client.get(path, headers={"If-None-Match": tag}).status_code == 304, path


def parse_csv(text: str) -> list[dict]:
    import csv
    import io

    return list(csv.DictReader(io.StringIO(text)))


def num(s: str):
    return None if s == "" else float(s)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def pid_alive(pid: int) -> bool:
    from server.executors.base import pid_alive as alive

    return alive(pid)


def _proc(pid: int) -> tuple[str, int]:
    """(state letter, CPU ticks used) of a process, from /proc/<pid>/stat; ("?", 0) once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return "?", 0
    return fields[0], int(fields[11]) + int(fields[12])  # state, utime + stime


def wait_gone(pid: int, what: str, stuck_after: float = 60.0, timeout: float = 240.0, log=None) -> None:
    """Wait until process `pid` has exited on its own. A process that is slow because the machine is busy
    (runnable, or still using CPU) is waited for up to `timeout`; one that sleeps without using any CPU
    for `stuck_after` seconds is stuck: then its Python stacks are dumped into its log (the workers
    register faulthandler on SIGUSR2) and the wait fails with its state and `log()`'s tail."""
    deadline = time.monotonic() + timeout
    last_cpu, idle_since = -1, time.monotonic()
    while pid_alive(pid):
        state, cpu = _proc(pid)
        now = time.monotonic()
        if cpu != last_cpu or state == "R":
            last_cpu, idle_since = cpu, now
        if now - idle_since > stuck_after or now > deadline:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGUSR2)
            time.sleep(1.0)
            why = "stuck" if now - idle_since > stuck_after else "still running"
            try:
                wchan = Path(f"/proc/{pid}/wchan").read_text()
            except OSError:
                wchan = "?"
            raise AssertionError(f"{what}: pid {pid} {why} (state {state}, wchan {wchan}, {cpu} CPU ticks)"
                                 + (f"\n{log()}" if log else ""))
        time.sleep(0.2)


class Serve:
    """A real `htlab serve` subprocess on a free loopback port, with its own database."""

    def __init__(self, tmp_path, db=None, workers: int = 1, checkpoint_every: int = 16):
        import httpx

        self.tmp_path = tmp_path
        self.db = db or tmp_path / "htlab.sqlite"
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log_path = tmp_path / f"serve-{self.port}.log"
        cmd = [sys.executable, "-m", "server.cli", "serve", "--port", str(self.port), "--db", str(self.db),
               "--workers", str(workers), "--checkpoint-every", str(checkpoint_every), "--log-level", "warning"]
        self.log = open(self.log_path, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=self.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self.client = httpx.Client(base_url=self.url, timeout=30)
        self.worker_pids: list[int] = []
        try:
            health = wait_for(self._health, 120, 0.25, "htlab serve to answer /api/health")
            self.worker_pids = [w["pid"] for w in health["executor"]["workers"]]
        except BaseException:
            self.kill()
            raise

    def _health(self):
        import httpx

        if self.proc.poll() is not None:
            raise AssertionError(f"htlab serve exited with {self.proc.returncode}:\n{self.output()}")
        try:
            r = self.client.get("/api/health")
        except httpx.TransportError:
            return None
        h = r.json()
        return h if h["executor"] and all(w["alive"] for w in h["executor"]["workers"]) else None

    def output(self) -> str:
        if not self.log.closed:
            self.log.flush()
        return self.log_path.read_text(errors="replace")[-4000:]

    def stop(self, sig=signal.SIGINT, timeout: float = 60) -> int:
        self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout)
        finally:
            self.client.close()
            self.log.close()

    def kill(self) -> None:
        """SIGKILL the server (and, in a cleanup, any worker it left)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(30)
        self.client.close()
        self.log.close()

    def cleanup(self) -> None:
        self.kill()
        for pid in self.worker_pids:
            if pid_alive(pid):
                os.kill(pid, signal.SIGKILL)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.cleanup()


# ---------------------------------------------------------------------------------------------- executors
class _App:
    """An app on its own database and executor (`client`, `storage`), entered as its lifespan: submit, read
    and wait for jobs."""

    def __enter__(self):
        self.client.__enter__()  # lifespan: executor.start()
        return self

    def __exit__(self, *exc):
        self.client.__exit__(*exc)  # lifespan: executor.stop()
        self.storage.close()

    def submit(self, body) -> dict:
        r = self.client.post("/api/jobs", json=body)
        assert r.status_code == 201, r.text
        return r.json()

    def job(self, job_id) -> dict:
        return self.client.get(f"/api/jobs/{job_id}").json()

    def wait(self, job_id, timeout=240) -> dict:
        return wait_for(lambda: (j := self.job(job_id))["status"] in FINAL and j, timeout, 0.1, f"job {job_id}")


class LocalApp(_App):
    """The app with a local executor of `workers` real worker processes on its own database, like
    `htlab serve --workers N`, with short intervals so stops and recoveries happen within seconds."""

    def __init__(self, tmp_path, name="local", workers: int = 2, settings=None):
        from server.executors.local import LocalExecutor

        (tmp_path / name).mkdir(exist_ok=True)
        self.settings = Settings(db_path=tmp_path / name / "h.sqlite", checkpoint_every=8, cancel_grace=2.0,
                                 kill_grace=2.0, heartbeat_every=0.25, poll_interval=0.1, workers=workers,
                                 **(settings or {}))
        self.storage = Storage(self.settings.db_path)
        self.ex = LocalExecutor(self.storage, self.settings, workers=workers, tick=0.1)
        self.client = TestClient(create_app(storage=self.storage, settings=self.settings, executor=self.ex))


class RayApp(_App):
    """The app with a ray executor on its own database, like `htlab serve --executor ray`."""

    def __init__(self, tmp_path, name="ray", settings=None, **opts):
        from server.executors.ray import RayExecutor

        (tmp_path / name).mkdir(exist_ok=True)
        # worker_nice 0: tasks compete with the suite's other processes as equals (server_fixtures.SAME_PRIORITY);
        # test_ray_tasks_run_at_the_worker_nice checks the knob
        opts_ = {"checkpoint_every": 8, "cancel_grace": 1.0, "kill_grace": 1.0, "heartbeat_every": 0.5,
                 "worker_nice": 0, **(settings or {})}
        self.settings = Settings(db_path=tmp_path / name / "h.sqlite", **opts_)
        self.storage = Storage(self.settings.db_path)
        self.ex = RayExecutor(self.storage, self.settings, workers=1, **opts)
        self.client = TestClient(create_app(storage=self.storage, settings=self.settings, executor=self.ex))

    def wait(self, job_id, timeout=60) -> dict:
        return super().wait(job_id, timeout)


def differences(a, b, path: str = "") -> list[str]:
    """Where two JSON-like values differ (for assertion messages)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b), key=str) for d in differences(a.get(k), b.get(k), f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in differences(x, y, f"{path}[{i}]")]
    return [] if a == b else [f"{path}: {str(a)[:120]} != {str(b)[:120]}"]


def outcome(client, job: dict) -> dict:
    """Everything a job produced, by run label: curve, evaluation (trials and summary), and the study."""
    out = {}
    for rid in job["run_ids"]:
        run = client.get(f"/api/runs/{rid}").json()
        ev = client.get(f"/api/runs/{rid}/evaluation")
        out[run["label"]] = {"curve": client.get(f"/api/runs/{rid}/curve").json()["points"],
                             "evaluation": ev.json()["trials"] if ev.status_code == 200 else None,
                             "summary": {k: v for k, v in run["summary"].items() if k != "eval_id"},
                             "status": run["status"], "episodes_done": run["episodes_done"]}
    if job["kind"] == "study":
        study = client.get(f"/api/studies/{job['id']}").json()["results"]
        study["runs"] = [{k: v for k, v in r.items() if k != "run_id"} for r in study["runs"]]
        for v in study["studies"][job["request"]["name"]]["variants"]:
            # the potential's value and statistics (core.potential.exact) are sums whose last bit follows the BLAS
            # thread count (OMP_NUM_THREADS=1 in a Ray task): equal to 12 digits; every trial of every
            # policy, the optimum's too, bit for bit
            v["potential"] = near(v["potential"])
        out["study"] = study
    return out


class Near(float):
    """A float equal to any float within 1e-12 of it (relative)."""

    def __eq__(self, other):
        return isinstance(other, float) and math.isclose(self, other, rel_tol=1e-12, abs_tol=1e-15)

    __hash__ = float.__hash__


def near(x):
    if isinstance(x, float):
        return Near(x)
    if isinstance(x, dict):
        return {k: near(v) for k, v in x.items()}
    return [near(v) for v in x] if isinstance(x, list) else x


def same_results(got: dict, ref: dict) -> None:
    """Two `pipeline.run` results (label -> curve, trials, baselines) hold the same runs, value for value:
    what every executor (Ray tasks, local worker processes) must give for a plan."""
    import numpy as np

    assert list(got) == list(ref)
    for label, r in ref.items():
        g = got[label]
        assert g["curve"] == r["curve"], label
        for f in ("score", "completion_step", "failed", "completion_score"):
            assert np.array_equal(getattr(g["trials"], f), getattr(r["trials"], f)), (label, f)
        assert set(g.get("baselines", {})) == set(r.get("baselines", {}))
        for name, b in r.get("baselines", {}).items():
            assert np.array_equal(g["baselines"][name].score, b.score), (label, name)


def local_outcome(client, settings, body) -> dict:
    """The same job through the local executor's worker code (what `local` worker processes run)."""
    job = client.post("/api/jobs", json=body).json()
    assert drain(settings) == ["succeeded"]
    return outcome(client, client.get(f"/api/jobs/{job['id']}").json())


def study_body(episodes=24, seeds=(0, 1), presets=("fig4-nh1", "fig4-nh2"), checkpoint_every=8, trials=20,
               **kw):
    return {"kind": "study", "name": "pair", "evaluation": {"trials": trials}, "checkpoint_every": checkpoint_every,
            "configs": [{"preset": p, "episodes": episodes, "num_envs": 8, "config": FAST, "seed": s, "label": p,
                         **kw} for p in presets for s in seeds]}
