"""A two-node Ray cluster on this machine (ray.cluster_utils.Cluster: a head and a worker node, one CPU each,
started and stopped by this module). The worker node is removed without grace while it trains a task: the
driver retries that task on the head node from the checkpoint it last shipped, and the job ends exactly as
on the local executor."""

from __future__ import annotations

import pytest
from server_fixtures import SAME_PRIORITY
from server_helpers import RayApp, differences, local_outcome, outcome, study_body, wait_for

pytestmark = [pytest.mark.ray, pytest.mark.timeout(240)]
MB = 1024**2


@pytest.fixture(scope="module")
def cluster():
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    if ray.is_initialized():
        ray.shutdown()
    # a lost node is noticed in about 2 s instead of Ray's default 30 s
    fast = {"health_check_initial_delay_ms": 0, "health_check_period_ms": 500, "health_check_failure_threshold": 4,
            **SAME_PRIORITY}
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False,
                                                      "object_store_memory": 100 * MB, "_system_config": fast})
    try:
        worker = c.add_node(num_cpus=1, object_store_memory=100 * MB)
        ray.init(address=c.address, log_to_driver=False)
        c.wait_for_nodes()
        yield c, worker
    finally:
        ray.shutdown()
        c.shutdown()


def test_a_lost_node_s_task_resumes_on_the_other_node_from_its_checkpoint(cluster, tmp_path, client, settings):
    c, worker = cluster
    body = study_body(episodes=160, presets=("fig4-nh1",), checkpoint_every=16, horizon=10)  # 2 tasks, 2 nodes
    with RayApp(tmp_path, runs_per_task=1) as app:
        job = app.submit(body)

        def checkpointed_on_the_worker():
            for t in app.ex.tasks(job["id"]):
                run = app.storage.get_run(t["run_ids"][0])
                if t["node"] == worker.node_id and (run["checkpoint_episode"] or 0) >= 16:
                    return t
            return None

        victim = wait_for(checkpointed_on_the_worker, 120, 0.02, "a task on the worker node to checkpoint")
        c.remove_node(worker, allow_graceful=False)  # its raylet and worker processes are killed
        done = app.wait(job["id"], 120)
        assert done["status"] == "succeeded", done["error"]
        retries = done["result"]["ray"]["retries"]
        assert len(retries) == 1 and retries[0]["task"] == victim["index"] and retries[0]["resumes_at"] >= 16
        assert "node" in retries[0]["error"].lower(), retries[0]["error"]
        tasks = app.ex.tasks(job["id"])
        assert [t["tries"] for t in tasks] == [2 if t["index"] == victim["index"] else 1 for t in tasks]
        assert {t["node"] for t in tasks} == {c.head_node.node_id}  # the retry ran where the other task did
        assert f"retry 1 of 2 from its checkpoint at episode {retries[0]['resumes_at']}" in done["note"]
        got = outcome(app.client, done)
    assert got == (ref := local_outcome(client, settings, body)), differences(got, ref)[:5]
