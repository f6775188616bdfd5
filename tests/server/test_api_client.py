"""A typed Python client generated from the served OpenAPI document, as a new user would make it
(`openapi-python-client generate --url http://HOST/openapi.json`), against a real `htlab serve` on loopback:
`POST /api/jobs` takes one generated model per form of every job kind (no `Any`), each model has the
server model's fields and required fields, and one job of each form goes through its typed model: the
server queues it with the request as sent, the train job trains, its run is evaluated, the others are
cancelled through the client (so the one worker does not train a study for minutes)."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import typing

import pytest
from server_helpers import FAST, Serve, wait_for

from server.api.schemas.jobs import JOB_MODELS

pytestmark = pytest.mark.slow
PACKAGE = "htlab_client"
FINAL = ("succeeded", "failed", "cancelled")


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    with Serve(tmp_path_factory.mktemp("client"), workers=1) as s:
        yield s


@pytest.fixture(scope="module")
def generated(served, tmp_path_factory):
    """The client package generated from the running server's /openapi.json, imported."""
    out = tmp_path_factory.mktemp("generated")
    config = out / "config.json"
    config.write_text(json.dumps({"post_hooks": []}))  # no ruff formatting pass: the code is the same
    cmd = [sys.executable, "-m", "openapi_python_client", "generate", "--url", f"{served.url}/openapi.json",
           "--output-path", str(out / PACKAGE), "--meta", "none", "--config", str(config)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "Warning" not in r.stdout + r.stderr, r.stdout + r.stderr
    sys.path.insert(0, str(out))
    try:
        yield importlib.import_module(PACKAGE)
    finally:
        sys.path.remove(str(out))
        for name in [n for n in sys.modules if n == PACKAGE or n.startswith(PACKAGE + ".")]:
            del sys.modules[name]


def api(generated, module: str):
    return importlib.import_module(f"{PACKAGE}.api.{module}")


def model(generated, name: str):
    return getattr(importlib.import_module(f"{PACKAGE}.models"), name)


def contains(stored, sent) -> bool:
    """`stored` holds everything in `sent` (the server adds defaults)."""
    if isinstance(sent, dict):
        return isinstance(stored, dict) and all(k in stored and contains(stored[k], v) for k, v in sent.items())
    if isinstance(sent, list):
        return isinstance(stored, list) and len(stored) == len(sent) and all(map(contains, stored, sent))
    return stored == sent


def test_the_job_body_is_one_typed_model_per_form(generated):
    create = api(generated, "jobs.create_job")
    body = typing.get_type_hints(create.sync)["body"]
    assert {t.__name__ for t in typing.get_args(body)} == {m.__name__ for m in JOB_MODELS}, body


@pytest.mark.parametrize("server_model", JOB_MODELS, ids=lambda m: m.__name__)
def test_each_generated_model_has_the_server_models_fields(generated, server_model):
    import attrs

    cls = model(generated, server_model.__name__)
    fields = {f.name: f for f in attrs.fields(cls) if f.name != "additional_properties"}
    assert set(fields) == set(server_model.model_fields)
    required = {n for n, f in fields.items() if f.default is attrs.NOTHING}
    assert required == {n for n, f in server_model.model_fields.items() if f.is_required()}
    assert all(f.type not in ("Any", "Any | Unset") for f in fields.values()), fields


def bodies(m, run_id: int) -> dict:
    """One body of every form but the first train, built from the generated models alone."""
    fast = m.LearnerIn(**FAST["learner"])
    team = m.TeamIn(agents=[m.AgentIn(fire=2, rescue=2), m.AgentIn(fire=3, rescue=1)])
    full = m.FullConfigIn(scenario=m.ScenarioIn(houses=3, horizon=10), team=team, learner=fast)
    return {
        "EvaluateJobCreate": m.EvaluateJobCreate(kind="evaluate", run_id=run_id, trials=20, heavy=True),
        "TrainConfigJobCreate": m.TrainConfigJobCreate(kind="train", config=full, episodes=16, num_envs=8,
                                                       label="two agents", tags=["client"]),
        "StudyNamedJobCreate": m.StudyNamedJobCreate(kind="study", study=m.Study.FIG4A, quick=True, episodes=8,
                                                     seeds=1, trials=10, variants=[m.ModellingVariant.U_NEWS]),
        "StudyCustomJobCreate": m.StudyCustomJobCreate(
            kind="study", name="pair", evaluation=m.EvaluationIn(trials=10),
            configs=[m.PresetRunIn(preset=m.Preset.FIG4_NH0, episodes=8, label="a",
                                   config=m.ConfigIn(learner=fast)),
                     m.ConfigRunIn(config=full, episodes=8, label="b")]),
        "SweepJobCreate": m.SweepJobCreate(
            kind="sweep", preset=m.Preset.FIG4_NH1, config=m.ConfigIn(learner=fast), seeds=1, episodes=8, trials=10,
            vary=[m.VaryIn(field=m.VaryInField.THETA, agents=[0], values=[0.5, 5.0])]),
        "PotentialPresetJobCreate": m.PotentialPresetJobCreate(kind="potential", preset=m.Preset.FIG4_NH1, horizon=6,
                                                               evaluation=m.EvaluationIn(trials=20)),
        "PotentialConfigJobCreate": m.PotentialConfigJobCreate(kind="potential", config=full, heavy=True,
                                                               evaluation=m.EvaluationIn(trials=20)),
        "SearchJobCreate": m.SearchJobCreate(
            kind="search", team_size=2, budget=m.BudgetIn(mean=m.MeanIn(fire=1.5, rescue=1.5)),
            ranges=m.RangesIn(fire=[0, 3], rescue=[0, 3]), horizon=5, top=2, random=1, seeds=1, episodes=8,
            trials=10, rungs=2, learner=fast),
    }


def test_one_job_of_each_form_through_its_typed_model(served, generated):
    m = importlib.import_module(f"{PACKAGE}.models")
    create, get, cancel = (api(generated, f"jobs.{n}") for n in ("create_job", "get_job", "cancel_job"))
    client = importlib.import_module(PACKAGE).Client(base_url=served.url, timeout=30,
                                                     raise_on_unexpected_status=True)

    def submit(body):
        job = create.sync(client=client, body=body)
        assert isinstance(job, m.JobPublic), job
        assert job.kind.value == body.kind and job.status == m.JobStatus.QUEUED
        assert contains(job.request.to_dict(), body.to_dict()), (job.request.to_dict(), body.to_dict())
        return job

    def final(job_id: int):
        return wait_for(lambda: (j := get.sync(client=client, job_id=job_id)).status.value in FINAL and j,
                        what=f"job {job_id} to finish")

    fast = m.ConfigIn(learner=m.LearnerIn(**FAST["learner"]))
    first = m.TrainPresetJobCreate(kind="train", preset=m.Preset.FIG4_NH1, episodes=16, num_envs=8, seed=0,
                                   config=fast)
    trained = final(submit(first).id)
    assert trained.status == m.JobStatus.SUCCEEDED, trained.error
    rest = bodies(m, trained.run_id)
    assert {type(first).__name__, *rest} == {mo.__name__ for mo in JOB_MODELS}  # every form, once

    evaluated = submit(rest.pop("EvaluateJobCreate"))
    assert evaluated.run_id == trained.run_id
    potentials = [submit(rest.pop(k)) for k in ("PotentialPresetJobCreate", "PotentialConfigJobCreate")]
    for j in potentials:  # seconds each: their answers, as POST /api/potential gives them
        done = final(j.id)
        assert done.status == m.JobStatus.SUCCEEDED and not done.run_ids, done.error
        result = done.result.to_dict()
        assert result["method"] == "exact" and result["simulated"]["trials"] == 20
    assert potentials[1].request.to_dict()["heavy"] is True
    queued = [submit(b) for b in rest.values()]
    assert all(j.run_ids for j in queued if j.kind != m.JobKind.SEARCH)  # a search plans its runs as it goes
    for j in queued:
        assert cancel.sync(client=client, job_id=j.id).cancel_requested
    assert final(evaluated.id).status == m.JobStatus.SUCCEEDED
    assert {final(j.id).status for j in queued} <= {m.JobStatus.CANCELLED, m.JobStatus.SUCCEEDED}


def test_the_potential_endpoint_through_its_typed_models(served, generated):
    """POST /api/potential's body is one generated model per form (preset, config) and its answer a typed
    PotentialPublic; beyond the request bound, the typed ErrorPublic names the job kind that computes it."""
    m = importlib.import_module(f"{PACKAGE}.models")
    post = api(generated, "potential.potential_of_config")
    body = typing.get_type_hints(post.sync)["body"]
    assert {t.__name__ for t in typing.get_args(body)} == {"PotentialPresetCreate", "PotentialConfigCreate"}, body
    client = importlib.import_module(PACKAGE).Client(base_url=served.url, timeout=60)
    got = post.sync(client=client, body=m.PotentialPresetCreate(preset=m.Preset.FIG4_NH1, horizon=6,
                                                               evaluation=m.RequestEvaluationIn(trials=20)))
    assert isinstance(got, m.PotentialPublic) and got.method.value == "exact" and got.simulated.trials == 20
    team = m.TeamIn(agents=[m.AgentIn(fire=2, rescue=2)] * 3)
    big = post.sync(client=client, body=m.PotentialConfigCreate(
        config=m.FullConfigIn(scenario=m.ScenarioIn(houses=4), team=team)))
    assert isinstance(big, m.ErrorPublic) and big.as_job == "potential" and big.field == "config.scenario.houses"
