"""What a finished run, evaluation or summary returns never changes (issue 23, item 2): it is served with a
weak ETag, and a request naming the current tag gets 304 with no body; anything that still changes has no
tag; an edit or a new evaluation is a new tag; large JSON and CSV answers are gzip-compressed for a
client that accepts it (server/api/caching.py)."""

from __future__ import annotations

import gzip

import pytest
from server_helpers import assert_revalidated, drain, study_body, train_body

FINISHED = ["/api/runs/{r}", "/api/runs/{r}/curve", "/api/runs/{r}/curve?after=10", "/api/runs/{r}/curve.csv",
            "/api/runs/{r}/evaluation", "/api/runs/{r}/evaluation?trial=3", "/api/runs/{r}/evaluation.csv",
            "/api/compare?runs={r}", "/api/compare.csv?runs={r}", "/api/compare.csv?runs={r}&table=summary"]


@pytest.fixture
def done_run(client, settings) -> int:
    job = client.post("/api/jobs", json=train_body(24, evaluation={"trials": 30})).json()
    assert drain(settings) == ["succeeded"]
    return job["run_id"]


@pytest.mark.parametrize("path", FINISHED)
def test_304_on_an_unchanged_finished_run(client, done_run, path):
    url = path.format(r=done_run)
    first = client.get(url)
    tag = first.headers["etag"]
    assert first.status_code == 200 and tag.startswith('W/"') and first.headers["cache-control"] == "private, no-cache"
    again = client.get(url, headers={"If-None-Match": tag})
    assert again.status_code == 304 and again.content == b"" and again.headers["etag"] == tag
    assert client.get(url, headers={"If-None-Match": f'"nope", {tag[2:]}'}).status_code == 304  # weak compare, lists
    assert client.get(url, headers={"If-None-Match": '"nope"'}).status_code == 200
    assert client.get(url).content == first.content  # the same answer, unconditionally


def test_an_edit_or_a_new_evaluation_is_a_new_tag(client, settings, done_run):
    url = f"/api/runs/{done_run}"
    tag = client.get(url).headers["etag"]
    assert client.patch(url, json={"label": "renamed"}).status_code == 200
    r = client.get(url, headers={"If-None-Match": tag})
    assert r.status_code == 200 and r.json()["label"] == "renamed" and r.headers["etag"] != tag
    ev_url = f"/api/runs/{done_run}/evaluation"
    ev_tag = client.get(ev_url).headers["etag"]
    assert client.post("/api/jobs", json={"kind": "evaluate", "run_id": done_run, "trials": 12}).status_code == 201
    assert drain(settings) == ["succeeded"]
    r = client.get(ev_url, headers={"If-None-Match": ev_tag})
    assert r.status_code == 200 and r.json()["protocol"]["trials"] == 12 and r.headers["etag"] != ev_tag
    assert client.get(f"{ev_url}?window=5").headers["etag"] != client.get(ev_url).headers["etag"]  # per query


def test_what_still_changes_has_no_tag(client, settings):
    job = client.post("/api/jobs", json=train_body(24, evaluation={"trials": 30})).json()
    rid = job["run_id"]
    for path in (f"/api/runs/{rid}", f"/api/runs/{rid}/curve", f"/api/compare?runs={rid}", f"/api/jobs/{job['id']}"):
        r = client.get(path)
        assert r.status_code == 200 and "etag" not in r.headers, path
        assert client.get(path, headers={"If-None-Match": "*"}).status_code == 200  # nothing to match yet


def test_a_finished_studys_summary_and_csvs_have_tags(client, settings):
    job = client.post("/api/jobs", json=study_body(episodes=16)).json()
    assert client.get(f"/api/studies/{job['id']}").headers.get("etag") is None  # queued
    assert drain(settings) == ["succeeded"]
    assert_revalidated(client, f"/api/studies/{job['id']}", f"/api/studies/{job['id']}/summary.csv",
                       f"/api/studies/{job['id']}/claims.csv")


def test_large_json_and_csv_are_compressed_for_a_client_that_accepts_gzip(client, done_run):
    for path in (f"/api/runs/{done_run}/evaluation", f"/api/runs/{done_run}/curve.csv"):
        raw = client.get(path, headers={"Accept-Encoding": "identity"})
        assert "content-encoding" not in raw.headers and len(raw.content) > 1024
        with client.stream("GET", path, headers={"Accept-Encoding": "gzip"}) as r:
            body = b"".join(r.iter_raw())
        assert r.headers["content-encoding"] == "gzip" and "accept-encoding" in r.headers["vary"].lower()
        assert gzip.decompress(body) == raw.content and len(body) < len(raw.content) / 2
    small = client.get("/api/health", headers={"Accept-Encoding": "gzip"})
    assert "content-encoding" not in small.headers  # under 1 kB: not worth it
    page = client.get("/", headers={"Accept-Encoding": "gzip"})
    assert page.status_code == 200 and "content-encoding" not in page.headers  # static files as they are
