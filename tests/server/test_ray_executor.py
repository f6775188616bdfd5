"""The `ray` executor against a real local Ray instance (started once for the module): a study job gives the
results the local executor gives for the same seeds; cancel reaches the tasks (flag, then ray.cancel); a lost
worker's task is retried from its shipped checkpoint, visibly; the mailbox actor killed with messages in it
restarts and loses none; a database that refuses a write requeues the job and the dispatcher backs off;
shutdown checkpoints and requeues; `htlab serve --executor ray --ray-address` end to end; `run_plan_on_ray`
equals `core.studies.catalog.run`; and without the extra, `--executor ray` says how to install it. (A node of a
two-node cluster lost mid-task: test_ray_cluster.py.)"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time

import pytest
from server_helpers import (
    RayApp,
    differences,
    drain,
    free_port,
    local_outcome,
    near,
    outcome,
    same_results,
    study_body,
    train_body,
    wait_for,
)

from server.settings import Settings
from storage import FINAL, Storage

pytestmark = [pytest.mark.ray, pytest.mark.timeout(180)]
HINT = "pip install 'htlab[ray]'"


def test_study_and_train_jobs_on_ray_match_local(ray_instance, tmp_path, client, settings):
    study, train = study_body(), train_body(24, seed=3, evaluation={"trials": 25})
    with RayApp(tmp_path, runs_per_task=2) as app:  # the 4 runs as 2 tasks of 2 stacked runs
        s_job, t_job = app.submit(study), app.submit(train)
        s_done, t_done = app.wait(s_job["id"]), app.wait(t_job["id"])
        assert s_done["status"] == t_done["status"] == "succeeded", (s_done["error"], t_done["error"])
        for v in app.client.get(f"/api/studies/{s_job['id']}").json()["results"]["studies"]["pair"]["variants"]:
            assert {"random", "stay", "worst", "optimum"} <= set(v["baselines"]) and v["potential"]["value"]
        assert s_done["result"]["ray"]["task_runs"] == [2, 2] and s_done["result"]["ray"]["retries"] == []
        assert "2 ray tasks" in s_done["note"]
        assert [t["status"] for t in app.ex.tasks(s_job["id"])] == ["done"] * 2
        got_study, got_train = outcome(app.client, s_done), outcome(app.client, t_done)
        for rid in s_done["run_ids"]:  # the server holds every run's checkpoint, shipped back by its task
            run = app.client.get(f"/api/runs/{rid}").json()
            assert run["checkpoint_episode"] == 24 and (app.settings.run_dir(rid) / "state.pt").is_file()
        evaluate = app.submit({"kind": "evaluate", "run_id": t_done["run_id"], "trials": 30})
        e_done = app.wait(evaluate["id"])
        assert e_done["status"] == "succeeded" and e_done["result"]["eval_id"]
        e_trials = app.client.get(f"/api/runs/{t_done['run_id']}/evaluation").json()["trials"]
        assert app.client.get("/api/health").json()["executor"]["executor"] == "ray"
    assert got_study == (ref := local_outcome(client, settings, study)), differences(got_study, ref)[:5]
    assert got_train == (ref := local_outcome(client, settings, train)), differences(got_train, ref)[:5]
    ref_run = client.get("/api/jobs", params={"kind": "train"}).json()["items"][0]["run_id"]
    client.post("/api/jobs", json={"kind": "evaluate", "run_id": ref_run, "trials": 30})
    assert drain(settings) == ["succeeded"]
    assert e_trials == client.get(f"/api/runs/{ref_run}/evaluation").json()["trials"]


def test_run_plan_on_ray_equals_studies_run(ray_instance):
    from core.learning.config import LearnerParams
    from core.studies import catalog as studies
    from server.executors.ray_study import run_plan_on_ray

    lp = LearnerParams(hidden=(16,), learning_starts=64, batch_size=16, buffer_size=2000)
    plan = studies.plan("fig4a", True, episodes=24, seeds=2, trials=20, learner=lp)
    ref = studies.run(plan)
    for per_task in (1, 4):  # one task per team x seed; at most 4 a task: pipeline.stacks cuts the 6 runs 3 + 3
        seen = []
        got = run_plan_on_ray(plan, lambda done, total, seen=seen: seen.append((done, total)), runs_per_task=per_task)
        assert seen[-1] == (plan.total_episodes, plan.total_episodes)
        same_results(got, ref)
        summary = studies.summarize("fig4a", plan, got)
        for v in summary["studies"]["fig4a"]["variants"]:  # the potential's sums follow the BLAS thread count
            v["potential"] = near(v["potential"])
        assert summary == studies.summarize("fig4a", plan, ref)


def test_cancel_reaches_the_ray_tasks(ray_instance, tmp_path):
    body = study_body(episodes=4000, seeds=(0, 1), checkpoint_every=400)  # 4 tasks on 2 CPUs: 2 run, 2 wait
    # cancel_grace 5 s: a running task sees the flag in the reply to its next round's post, which on a loaded
    # machine can take longer than the 1 s the other tests give it (then it is ray.cancel-ed and "flag" is missing)
    with RayApp(tmp_path, settings={"cancel_grace": 5.0}, runs_per_task=1) as app:
        job = app.submit(body)
        wait_for(lambda: app.job(job["id"])["episodes_done"] > 0, 60, 0.1, "training to start")
        asked = time.monotonic()
        assert app.client.post(f"/api/jobs/{job['id']}/cancel").json()["cancel_requested"]
        done = app.wait(job["id"], 30)
        took = time.monotonic() - asked
        assert done["status"] == "cancelled" and took < 10, took
        tasks = app.ex.tasks(job["id"])
        assert all(t["status"] == "cancelled" for t in tasks)
        ended = sorted(t["ended"] for t in tasks)
        # the running tasks stopped at their next round (the flag), the queued ones were ray.cancel-ed
        assert "flag" in ended and "ray.cancel" in ended, ended
        runs = [app.client.get(f"/api/runs/{r}").json() for r in done["run_ids"]]
        assert {r["status"] for r in runs} == {"cancelled"} and any(r["episodes_done"] < 4000 for r in runs)


def test_a_lost_worker_is_retried_from_its_checkpoint(ray_instance, tmp_path, client, settings):
    body = study_body(episodes=200, seeds=(0, 1), presets=("fig4-nh1",), checkpoint_every=16)
    with RayApp(tmp_path, runs_per_task=1) as app:
        job = app.submit(body)
        first = job["run_ids"][0]

        def running_task():
            t = app.ex.tasks(job["id"])
            run = app.storage.get_run(first)
            return t and t[0]["pid"] and (run["checkpoint_episode"] or 0) >= 16 and t[0]

        victim = wait_for(running_task, 60, 0.02, "task 1 to checkpoint")
        os.kill(victim["pid"], signal.SIGKILL)  # what a lost node does to its tasks
        done = app.wait(job["id"], 90)
        assert done["status"] == "succeeded", done["error"]
        retries = done["result"]["ray"]["retries"]
        assert len(retries) == 1 and retries[0]["task"] == 0 and retries[0]["resumes_at"] >= 16
        assert "lost" in retries[0]["error"].lower() or "died" in retries[0]["error"].lower()
        tasks = app.ex.tasks(job["id"])
        assert [t["tries"] for t in tasks] == [2, 1]  # the other task was not touched
        got = outcome(app.client, done)
    note = done["note"]
    assert "ray task 1/2 (run 1) lost" in note and "retry 1 of 2 from its checkpoint at episode" in note
    assert got == (ref := local_outcome(client, settings, body)), differences(got, ref)[:5]


def test_the_mailbox_restarts_and_loses_no_message(ray_instance, tmp_path, client, settings, monkeypatch):
    """The mailbox actor's process killed while it holds messages the driver has not taken: Ray restarts it
    (empty), the tasks post again what was not acknowledged, and the job ends exactly as on local."""
    from server.executors.ray import driver

    body = study_body(episodes=96, presets=("fig4-nh1",), checkpoint_every=16, horizon=10)
    hold = threading.Event()
    real = driver.JobDriver._drain
    monkeypatch.setattr(driver.JobDriver, "_drain", lambda self, timeout=0.05: None if hold.is_set()
                        else real(self, timeout))
    with RayApp(tmp_path, runs_per_task=1) as app:
        hold.set()  # the driver takes nothing: the tasks' first messages pile up in the mailbox
        job = app.submit(body)
        key = f"{job['id']}:1"  # its first attempt
        mailbox = app.ex.mailbox
        wait_for(lambda: ray_instance.get(mailbox.pending.remote(key)) >= 4, 60, 0.05, "messages in the mailbox")
        os.kill(ray_instance.get(mailbox.pid.remote()), signal.SIGKILL)
        hold.clear()
        done = app.wait(job["id"], 90)
        assert done["status"] == "succeeded", done["error"]
        assert done["result"]["ray"]["mailbox_restarts"] >= 1 and done["result"]["ray"]["retries"] == []
        assert sum(t["resent"] for t in app.ex.tasks(job["id"])) >= 1  # what the dead instance held, posted again
        got = outcome(app.client, done)
    assert got == (ref := local_outcome(client, settings, body)), differences(got, ref)[:5]


def test_a_database_that_refuses_a_write_requeues_the_job_and_the_dispatcher_backs_off(
        ray_instance, tmp_path, client, settings, monkeypatch):
    """As with a local worker: the attempt is counted, the job resumes from its checkpoint, and the slot waits
    (Backoff.delay) before it claims again."""
    body = train_body(96, checkpoint_every=16, evaluation={"trials": 20}, horizon=10)
    with RayApp(tmp_path, settings={"poll_interval": 0.1}) as app:
        st, refused = app.storage, []
        real = st.record_progress

        def flaky(job_id, attempt, **kw):
            if not refused and (st.get_run(st.get_job(job_id)["run_ids"][0])["checkpoint_episode"] or 0) >= 16:
                refused.append(attempt)
                raise sqlite3.OperationalError("database or disk is full")
            return real(job_id, attempt, **kw)

        monkeypatch.setattr(st, "record_progress", flaky)
        delays = []
        real_delay = app.ex.backoff.delay
        monkeypatch.setattr(app.ex.backoff, "delay", lambda t: (delays.append(t), real_delay(t))[1])
        job = app.submit(body)
        done = app.wait(job["id"], 90)
        assert done["status"] == "succeeded", done["error"]
        assert refused == [1] and done["attempts"] == 2 and 1 in delays
        assert ("storage unavailable: database or disk is full; requeued after attempt 1 of 3, resumes from its "
                "last checkpoint") in done["note"]
        got = outcome(app.client, done)
    assert got == (ref := local_outcome(client, settings, body)), differences(got, ref)[:5]


@pytest.mark.timeout(420)  # its own waits are 60 + 180 s, then the local reference trains the same body
def test_stop_checkpoints_and_requeues_then_resumes(ray_instance, tmp_path, client, settings):
    # long enough that a loaded machine cannot finish it between "some training" and the stop
    body = train_body(3200, checkpoint_every=400, evaluation={"trials": 20}, horizon=10)
    with RayApp(tmp_path) as app:
        job = app.submit(body)
        wait_for(lambda: app.job(job["id"])["episodes_done"] >= 40, 60, 0.05, "some training")
        db = app.settings.db_path
    # stopped mid-training: the task checkpointed on its way out and shipped the files; no attempt used
    st = Storage(db)
    j, run = st.get_job(job["id"]), st.get_run(job["run_id"])
    st.close()
    assert j["status"] == "queued" and j["attempts"] == 0 and "server stopped" in j["note"]
    assert run["status"] == "queued" and 40 <= (run["checkpoint_episode"] or 0) < 3200
    with RayApp(tmp_path) as app:  # same database: the server started again
        done = app.wait(job["id"], 180)  # a hang guard: a loaded machine trains the rest slowly
        assert done["status"] == "succeeded"
        got = outcome(app.client, done)
    assert got == (ref := local_outcome(client, settings, body)), differences(got, ref)[:5]


@pytest.mark.timeout(300)  # its tasks run at the served default worker_nice 10, behind the suite's processes
def test_htlab_serve_executor_ray_with_an_address(ray_instance, tmp_path):
    import httpx

    address = ray_instance.get_runtime_context().gcs_address
    port = free_port()
    log = open(tmp_path / "serve.log", "wb")  # noqa: SIM115 - closed below
    proc = subprocess.Popen([sys.executable, "-m", "server.cli", "serve", "--executor", "ray", "--ray-address",
                             address, "--port", str(port), "--db", str(tmp_path / "s.sqlite"), "--log-level",
                             "warning"], stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as c:

            def health():
                assert proc.poll() is None, (tmp_path / "serve.log").read_text()[-3000:]
                try:
                    return c.get("/api/health").json()
                except httpx.TransportError:
                    return None

            h = wait_for(health, 60, 0.2, "htlab serve --executor ray")
            assert h["executor"]["executor"] == "ray" and h["executor"]["address"] == address
            job = c.post("/api/jobs", json=train_body(16)).json()
            done = wait_for(lambda: (j := c.get(f"/api/jobs/{job['id']}").json())["status"] in FINAL and j, 200,
                            0.2, "the job")
            assert done["status"] == "succeeded" and done["episodes_done"] == 16
        proc.send_signal(signal.SIGINT)
        assert proc.wait(60) == 0
        assert ray_instance.is_initialized()  # a cluster it only connected to stays up
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(30)
        log.close()


def test_a_run_is_the_same_bit_for_bit_stacked_or_alone():
    """What lets the ray executor cut a stacked unit into tasks: every run of a stack of 4 ends with exactly the
    weights (not just the curve) it gets trained alone. (Per-network parameter blocks sit at other offsets
    in a bigger stack, so an optimizer kernel whose rounding depends on the offset breaks it.)"""
    import torch

    from core.learning.config import LearnerParams
    from core.learning.learner import make_trainer
    from core.studies import catalog as studies

    lp = LearnerParams(hidden=(16,), learning_starts=64, batch_size=16, buffer_size=2000)
    configs = studies.plan("fig6", True, episodes=48, seeds=2, learner=lp).groups[0].configs[:4]

    def trained(cfgs):
        t = make_trainer(cfgs)
        while not t.finished:
            t.run_round()
        return t

    stack = trained(configs)
    for k, cfg in enumerate(configs):
        alone = trained([cfg])
        n = alone.n
        assert stack.curves[k] == alone.curves[0], k
        for p_stack, p_alone in zip(stack.online.parameters(), alone.online.parameters(), strict=True):
            assert torch.equal(p_stack[k * n:(k + 1) * n], p_alone), f"run {k}: weights differ stacked vs alone"


def test_auto_split(monkeypatch):
    pytest.importorskip("ray")
    monkeypatch.delenv("HTLAB_RAY_RUNS_PER_TASK", raising=False)
    from server.executors.ray import STACKING_CURVE, auto_runs_per_task, runs_per_task_option, stack_cost, task_size

    assert [stack_cost(s) for s in STACKING_CURVE] == pytest.approx(list(STACKING_CURVE.values()))  # the points
    costs = [stack_cost(s) for s in range(1, 200)]
    assert all(a < b for a, b in zip(costs, costs[1:], strict=False))  # a bigger stack takes longer
    assert all(auto_runs_per_task(r, 64) == 1 for r in (1, 14, 64))  # a CPU for every run: a task each
    assert [auto_runs_per_task(r, 2) for r in (4, 8, 14)] == [2, 4, 7]  # fewer CPUs: one stack per CPU
    best_per_run = min(stack_cost(s) / s for s in range(1, 65))
    for runs, cpus in ((100, 2), (500, 8), (5000, 64)):  # many runs: every CPU busy, stacks near the sweet spot
        s = auto_runs_per_task(runs, cpus)
        assert stack_cost(s) / s <= 1.2 * best_per_run and -(-runs // s) >= cpus, (runs, cpus, s)
    assert task_size([8, 6], 2) == 7 and task_size([8, 6], 2, 3) == 3  # the job's runs together; or fixed
    assert runs_per_task_option(None) is None and runs_per_task_option("3") == 3
    with pytest.raises(ValueError, match="integer >= 1 or auto"):
        runs_per_task_option("0")


def test_without_the_extra_executor_ray_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    from server.cli import main
    from server.executors import create_executor

    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` meets without the extra
    for mod in [m for m in sys.modules if m.startswith(("server.executors.ray.", "server.executors.ray_study"))]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.delitem(sys.modules, "server.executors.ray", raising=False)
    s = Settings(db_path=tmp_path / "h.sqlite")
    st = Storage(s.db_path)
    try:
        with pytest.raises(RuntimeError, match=r"needs Ray: pip install 'htlab\[ray\]'"):
            create_executor("ray", st, s)
    finally:
        st.close()
    assert main(["serve", "--executor", "ray", "--db", str(tmp_path / "x.sqlite"), "--port", str(free_port())]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == f"htlab serve: --executor: executor 'ray' needs Ray: {HINT}"
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "--quick", "--only", "fig4a", "--episodes", "8", "--executor", "ray",
              "--out", str(tmp_path / "r")])
    assert str(e.value) == f"htlab reproduce: --executor ray needs Ray: {HINT}"
    assert "\n" not in str(e.value)


def test_a_potential_job_runs_as_one_ray_task_with_the_local_answer(ray_instance, tmp_path, client, settings):
    """A `potential` job on Ray: one task (never the server's process) whose answer is the local worker's."""
    body = {"kind": "potential", "preset": "fig4-nh1", "horizon": 6, "evaluation": {"trials": 40}}
    with RayApp(tmp_path) as app:
        done = app.wait(app.submit(body)["id"])
        assert done["status"] == "succeeded", done["error"]
        assert [t["status"] for t in app.ex.tasks(done["id"])] == ["done"]
        got = done["result"]
    client.post("/api/jobs", json=body)
    assert drain(settings) == ["succeeded"]
    ref = client.get("/api/jobs", params={"kind": "potential"}).json()["items"][0]["result"]
    volatile = {"seconds", "cpu_seconds", "cached"}
    # equal but for the last digits of the exact solve's sums, which follow the BLAS threads (docs/reproduction.md)
    want = near({k: v for k, v in ref.items() if k not in volatile})
    assert {k: v for k, v in got.items() if k not in volatile} == want
    assert got["method"] == "exact" and got["simulated"]["trials"] == 40


def test_ray_tasks_run_at_the_worker_nice(ray_instance, tmp_path):
    """A Ray task lowers its process to Settings.worker_nice, as a local worker does (the API answers first).
    Last in the module: the Ray worker process it lowers stays lowered (nicer_than_the_server only raises)."""
    body = {"kind": "potential", "preset": "fig4-nh1", "horizon": 4, "evaluation": {"trials": 10}}
    with RayApp(tmp_path, settings={"worker_nice": 7}) as app:
        done = app.wait(app.submit(body)["id"])
        assert done["status"] == "succeeded", done["error"]
        [task] = app.ex.tasks(done["id"])
        assert task["pid"] != os.getpid() and os.getpriority(os.PRIO_PROCESS, task["pid"]) >= 7
