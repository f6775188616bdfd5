"""Security: loopback by default, an API token off loopback (constant-time, every write, reads unless
--public-reads), CSV formula injection, no path from a request reaches the filesystem, CORS off unless
configured, a Content-Security-Policy with no external origin, Swagger UI served locally."""

from __future__ import annotations

import base64
import hashlib
import re
import sys
import uuid
from argparse import Namespace
from pathlib import Path
from urllib.parse import quote

import pytest
from server_helpers import drain, free_port, parse_csv, train_body

from server.api import security
from server.api.app import frontend_dir
from server.cli import build_parser, serve_flags
from server.csvout import cell, csv_text

TOKEN = "s3cret-token-for-tests-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
FAST = train_body()["config"]


# ---------------------------------------------------------------------------- binding
def test_serve_binds_loopback_by_default():
    assert build_parser().parse_args(["serve"]).host == "127.0.0.1"


@pytest.mark.parametrize("host,token,ok", [
    ("127.0.0.1", None, True), ("127.0.0.2", None, True), ("::1", None, True), ("[::1]", None, True),
    ("localhost", None, True), ("0.0.0.0", None, False), ("::", None, False), ("192.168.1.7", None, False),
    ("lab.example.org", None, False), ("0.0.0.0", TOKEN, True), ("127.0.0.1", "short", False)])
def test_binding_off_loopback_needs_a_token(host, token, ok):
    assert (security.check_bind(host, token) is None) == ok


def test_the_token_comes_from_the_flag_or_htlab_token():
    args = Namespace(host="0.0.0.0", token=None, public_reads=False, cors_origin=[], max_queued=100)
    opts, problem = serve_flags.serve_options(args, environ={"HTLAB_TOKEN": TOKEN})
    assert problem is None and opts["token"] == TOKEN
    opts, problem = serve_flags.serve_options(Namespace(**{**vars(args), "token": TOKEN + "x"}), environ={})
    assert problem is None and opts["token"] == TOKEN + "x"
    assert serve_flags.serve_options(args, environ={})[1].startswith("--host 0.0.0.0: ")
    bad = Namespace(**{**vars(args), "token": TOKEN, "cors_origin": ["https://x.org/path"]})
    assert serve_flags.serve_options(bad, environ={})[1].startswith("--cors-origin: ")


def test_serve_off_loopback_without_a_token_exits_with_one_line(tmp_path, capsys, monkeypatch):
    from server.cli import main

    monkeypatch.delenv("HTLAB_TOKEN", raising=False)
    db = tmp_path / "h.sqlite"
    for extra in (["--host", "0.0.0.0"], ["--host", "0.0.0.0", "--token", "abc"], ["--host", "10.1.2.3"]):
        assert main(["serve", "--port", str(free_port()), "--db", str(db), *extra]) == 2
        out, err = capsys.readouterr()
        assert len(err.strip().splitlines()) == 1 and err.startswith("htlab serve: ") and "token" in err, err
        assert not out
    assert not db.exists()  # refused before opening anything


# ---------------------------------------------------------------------------- the token
def _routes(app):
    """(method, path) of every API endpoint (from the OpenAPI schema), ids filled in."""
    for path, ops in app.openapi()["paths"].items():
        for m in ops:
            yield m.upper(), re.sub(r"\{\w+\}", "1", path)


MUTATING = ("POST", "PUT", "PATCH", "DELETE")


def test_every_mutating_endpoint_needs_the_token(make_client):
    c = make_client(token=TOKEN)
    mutating = sorted({(m, p) for m, p in _routes(c.app) if m in MUTATING})
    assert ("POST", "/api/jobs") in mutating and ("DELETE", "/api/runs/1") in mutating
    mutating += [("POST", "/"), ("PUT", "/index.html"), ("DELETE", "/js/api.js"), ("PATCH", "/api/jobs/1"),
                 ("PUT", "/api/anything"), ("POST", "/docs")]  # unknown routes, the catch-all, the static files
    for method, path in mutating:
        body = {"json": train_body(8)} if path == "/api/jobs" else {}
        for headers in ({}, {"Authorization": "Bearer wrong-token-0123456789"}, {"Authorization": TOKEN},
                        {"Cookie": f"{security.TOKEN_COOKIE}={TOKEN}"}):  # no scheme; a cookie never writes
            r = c.request(method, path, headers=headers, **body)
            assert r.status_code == 401, (method, path, headers, r.text)
            assert r.json()["field"] == "authorization" and r.headers["www-authenticate"].startswith("Bearer")
        r = c.request(method, path, headers=AUTH, **body)
        assert r.status_code != 401, (method, path, r.text)
    assert c.get("/api/jobs", headers=AUTH).json()["count"] == 1  # only the authorised submission landed


def test_reads_need_the_token_unless_public_reads(make_client):
    c = make_client(token=TOKEN)
    reads = sorted({p for m, p in _routes(c.app) if m == "GET" and p.startswith("/api")})
    assert "/api/runs/1/curve.csv" in reads and "/api/health" in reads
    for path in reads:
        assert c.get(path).status_code == 401, path
        assert c.get(path, headers=AUTH).status_code != 401, path
    cookie = {"Cookie": f"{security.TOKEN_COOKIE}={TOKEN}"}  # what the dashboard sets for CSV links
    assert c.get("/api/runs", headers=cookie).status_code == 200
    for open_path in ("/", "/index.html", "/js/api.js", "/docs", "/openapi.json", "/static/plotly.min.js"):
        assert c.get(open_path).status_code == 200, open_path  # no data there; the page asks for the token
    pub = make_client(token=TOKEN, public_reads=True)
    assert all(pub.get(p).status_code != 401 for p in reads)
    assert pub.post("/api/jobs", json=train_body(8)).status_code == 401  # writes still need it


def test_without_a_token_on_loopback_everything_is_open(client):
    assert client.post("/api/jobs", json=train_body(8)).status_code == 201
    assert client.get("/api/runs").status_code == 200


def test_the_token_is_compared_in_constant_time(make_client, monkeypatch):
    import hmac

    calls, real = [], hmac.compare_digest

    def spy(a, b):
        calls.append((a, b))
        return real(a, b)

    monkeypatch.setattr(security.hmac, "compare_digest", spy)
    c = make_client(token=TOKEN)
    assert c.post("/api/jobs", json=train_body(8), headers={"Authorization": "Bearer nope"}).status_code == 401
    assert c.get("/api/runs", headers=AUTH).status_code == 200
    assert calls == [(b"nope", TOKEN.encode()), (TOKEN.encode(), TOKEN.encode())]


# ---------------------------------------------------------------------------- CSV formula injection
@pytest.mark.parametrize("text", ["=1+1", "+1", "-1", "@SUM(A1)", "\tx", "\rx", "  =1+1",
                                  '=HYPERLINK("http://evil.example","click")'])
def test_csv_cells_that_start_a_formula_are_neutralised(text):
    assert cell(text) == "'" + text
    assert parse_csv(csv_text([{text: text}]))[0] == {"'" + text: "'" + text}  # header cells too


def test_csv_numbers_and_plain_text_are_left_alone():
    assert [cell(v) for v in (-1.5, -3, 0.25, None, True, "abc", "a=b", "1-2")] == \
        ["-1.5", "-3", "0.25", "", "true", "abc", "a=b", "1-2"]


def is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def test_formula_injection_through_run_labels_end_to_end(client, settings):
    evil = ['=HYPERLINK("http://evil.example","x")', "+cmd|' /C calc'!A0", "-2+3", "@SUM(A1:A2)", "\tTAB",
            "\rCR"]
    body = {"kind": "study", "name": "=evil()", "evaluation": {"trials": 4}, "tags": ["-1"],
            "configs": [{"preset": "fig4-nh1", "episodes": 8, "num_envs": 8, "config": FAST, "label": lab, "seed": i}
                        for i, lab in enumerate(evil)]}
    job = client.post("/api/jobs", json=body).json()
    train = client.post("/api/jobs", json=train_body(8, label="=1+2", tags=["-2"], evaluation={"trials": 4})).json()
    assert drain(settings) == ["succeeded", "succeeded"]
    r = client.get(f"/api/studies/{job['id']}/summary.csv")
    assert r.status_code == 200
    rows = parse_csv(r.text)
    assert sorted(row["label"] for row in rows) == sorted("'" + e for e in evil)
    # text cells never start a formula; numbers stay numbers (a CI bound or a potential fraction may be negative)
    assert all(not v.startswith(security_formula) for row in rows for v in row.values() if not is_number(v)
               for security_formula in ("=", "+", "-", "@", "\t", "\r"))
    assert '"' not in r.headers["content-disposition"].split('filename="', 1)[1][:-1]
    for path in (f"/api/runs/{train['run_id']}/curve.csv", f"/api/runs/{train['run_id']}/evaluation.csv"):
        r = client.get(path)
        name = r.headers["content-disposition"].split('filename="', 1)[1][:-1]
        assert r.status_code == 200 and re.fullmatch(r"htlab-run\d+-[A-Za-z0-9_.-]+\.csv", name), name


# ---------------------------------------------------------------------------- paths from requests
FS_EVENTS = {"open", "os.mkdir", "os.remove", "os.rename", "os.rmdir", "os.listdir", "os.scandir", "shutil.rmtree",
             "shutil.copyfile", "shutil.move", "os.truncate", "os.chmod", "os.symlink", "os.link", "os.utime",
             "sqlite3.connect"}
_audit = {"marker": None, "hits": []}


def _hook(event, args):
    m = _audit["marker"]
    if m is not None and event in FS_EVENTS and any(m in str(a) for a in args):
        _audit["hits"].append((event, args))


sys.addaudithook(_hook)  # audit hooks cannot be removed: this one is idle unless a marker is set


def test_no_endpoint_opens_a_path_taken_from_the_request(client, settings, tmp_path):
    tag = f"htlabtrav{uuid.uuid4().hex[:8]}"
    target = tmp_path / "outside"
    evil = [f"../../../../{target}/{tag}", f"/{target}/{tag}", f"..\\..\\{tag}", f"%2e%2e%2f{tag}", f"{tag}\x00.csv",
            f"file:///{target}/{tag}"]
    _audit["marker"], _audit["hits"] = tag, []
    (tmp_path / f"{tag}-probe").write_text("")  # the detector detects
    assert _audit["hits"] and _audit["hits"][0][0] == "open"
    _audit["hits"] = []
    try:
        statuses = []
        for s in evil:
            short = s[:64]
            agent = {"name": short}
            bodies = [
                {**train_body(8, label=short), "config": {**FAST, "team": {"name": short, "agents": [agent] * 3}}},
                {"kind": "study", "name": short, "evaluation": {"trials": 4},
                 "configs": [{"preset": "fig4-nh1", "episodes": 8, "num_envs": 8, "config": FAST, "label": short}]},
                {**train_body(8), "preset": s}, {**train_body(8), "tags": [s]},
                {"kind": "study", "study": s}, {"kind": "evaluate", "run_id": s},
                {**train_body(8), "config": {**FAST, "scenario": {"name": short}}},
            ]
            statuses += [client.post("/api/jobs", json=b).status_code for b in bodies]
            q = quote(s, safe="")
            for url, params in [("/api/runs", {"preset": s}), ("/api/runs", {"tag": s}), ("/api/runs", {"sort": s}),
                                ("/api/jobs", {"status": s}), ("/api/model", {"preset": s}),
                                ("/api/compare.csv", {"runs": s}), ("/api/runs/1/evaluation.csv", {"eval_id": s}),
                                (f"/api/runs/{q}", {}), (f"/api/studies/{q}/summary.csv", {}), (f"/{q}", {}),
                                (f"/static/docs/{q}", {})]:
                statuses.append(client.get(url, params=params).status_code)
            statuses.append(client.delete(f"/api/runs/{q}").status_code)
        assert 500 not in statuses and 201 in statuses
        outcomes = drain(settings)  # the jobs accepted with those strings in them, run by worker code
        assert outcomes and set(outcomes) == {"succeeded"}, outcomes
        for r in client.get("/api/runs").json()["items"]:  # and the CSVs of the runs they made
            assert client.get(f"/api/runs/{r['id']}/curve.csv").status_code == 200
    finally:
        _audit["marker"] = None
    assert _audit["hits"] == [], _audit["hits"]
    assert not target.exists() and not list(settings.data_dir.rglob(f"*{tag}*"))


TRAVERSALS = ["/../../../../etc/passwd", "/%2e%2e/%2e%2e/%2e%2e/etc/passwd", "/js/../../server/app.py",
              "/js/%2e%2e/%2e%2e/server/app.py", "/..%2f..%2f..%2fetc%2fpasswd", "//etc/passwd",
              "/static/docs/..%2f..%2f..%2fetc%2fpasswd", "/static/docs/%2e%2e", "/img/..%5c..%5capp.py"]


@pytest.mark.parametrize("path", TRAVERSALS)
def test_static_files_never_leave_their_directories(client, path):
    r = client.get(path)
    assert r.status_code in (400, 404), (path, r.status_code)
    assert b"root:" not in r.content and b"create_app" not in r.content


# ---------------------------------------------------------------------------- CORS
def test_cors_is_off_unless_configured(make_client):
    c = make_client()
    r = c.get("/api/health", headers={"Origin": "https://evil.example"})
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
    r = c.options("/api/jobs", headers={"Origin": "https://evil.example", "Access-Control-Request-Method": "POST"})
    assert "access-control-allow-origin" not in r.headers


def test_cors_allows_exactly_the_configured_origins(make_client):
    c = make_client(cors_origins=("https://lab.example.org",), token=TOKEN)
    pre = c.options("/api/jobs", headers={"Origin": "https://lab.example.org", "Access-Control-Request-Method": "POST",
                                          "Access-Control-Request-Headers": "authorization, content-type"})
    assert pre.status_code == 200 and pre.headers["access-control-allow-origin"] == "https://lab.example.org"
    r = c.get("/api/health", headers={"Origin": "https://lab.example.org", **AUTH})
    assert r.headers["access-control-allow-origin"] == "https://lab.example.org"
    r = c.get("/api/health", headers={"Origin": "https://evil.example", **AUTH})
    assert "access-control-allow-origin" not in r.headers
    assert "access-control-allow-credentials" not in r.headers


# ---------------------------------------------------------------------------- headers and CSP
def _directives(csp: str) -> dict[str, list[str]]:
    out = {}
    for part in csp.split(";"):
        words = part.split()
        if words:
            out[words[0]] = words[1:]
    return out


def _inline_hashes() -> list[str]:
    html = (frontend_dir() / "index.html").read_text()
    blocks = re.findall(r"<script(?![^>]*\bsrc=)[^>]*>(.*?)</script>", html, re.S)
    return [f"'sha256-{base64.b64encode(hashlib.sha256(b.encode()).digest()).decode()}'" for b in blocks]


@pytest.mark.parametrize("path", ["/", "/js/main.js", "/api/health", "/docs", "/api/nope", "/static/plotly.min.js"])
def test_every_response_has_a_csp_with_no_external_origin_and_the_other_headers(client, path):
    r = client.get(path)
    h = r.headers
    assert h["x-content-type-options"] == "nosniff" and h["referrer-policy"] == "no-referrer"
    assert h["x-frame-options"] == "DENY"
    d = _directives(h["content-security-policy"])
    assert d["default-src"] == ["'self'"] and d["frame-ancestors"] == ["'none'"] and d["object-src"] == ["'none'"]
    for name, sources in d.items():
        for s in sources:  # keywords, hashes, or same-origin data:/blob: URLs; never a host, a scheme or *
            assert s.startswith("'") or s in ("data:", "blob:"), (name, s)
    assert "'unsafe-eval'" not in d["script-src"] and "'unsafe-inline'" not in d["script-src"]
    assert set(d["script-src"]) == {"'self'", *_inline_hashes()}


def test_docs_are_served_without_a_cdn(client):
    html = client.get("/docs").text
    urls = re.findall(r'(?:src|href)="([^"]+)"', html)
    assert urls and all(u.startswith("/") and not u.startswith("//") for u in urls), urls
    assert "<script>" not in html  # no inline script to allow
    for u in urls:
        r = client.get(u)
        assert r.status_code == 200 and len(r.content) > 100, u
    assert client.get("/static/docs/swagger-ui-bundle.js").headers["content-type"].startswith("application/javascript")
    schema = client.get("/openapi.json").json()
    assert "/api/jobs" in schema["paths"]
    assert schema["components"]["securitySchemes"]["bearerAuth"]["scheme"] == "bearer"


def test_docs_fall_back_to_a_plain_page_without_fastapi_offline(storage, settings, monkeypatch):
    from server_helpers import TestClient

    from server.api import app as app_module

    monkeypatch.setattr(app_module, "swagger_assets", lambda: None)
    with TestClient(app_module.create_app(storage=storage, settings=settings)) as c:
        html = c.get("/docs").text
        assert "/api/jobs" in html and "/openapi.json" in html and "<script" not in html
        assert c.get("/static/docs/swagger-ui.css").status_code == 404


def test_frontend_has_no_external_reference():
    for f in Path(frontend_dir()).rglob("*"):
        if f.suffix in (".html", ".js", ".css"):
            text = f.read_text(errors="replace")
            assert not re.search(r"""(?:src|href)\s*=\s*["']?(?:https?:)?//""", text), f
            assert not re.search(r"""@import\s+url\(\s*["']?(?:https?:)?//""", text), f


# ---------------------------------------------------------------------------- other sites, DNS rebinding
def test_writes_from_another_site_are_refused(make_client):
    c = make_client()
    job = c.post("/api/jobs", json=train_body(8)).json()
    # a page elsewhere posting a form (no preflight) to cancel a job on the open local server
    r = c.post(f"/api/jobs/{job['id']}/cancel", headers={"Origin": "https://evil.example"})
    assert r.status_code == 403 and r.json()["field"] == "origin"
    r = c.post(f"/api/jobs/{job['id']}/cancel", headers={"Origin": "null"})
    assert r.status_code == 403
    assert c.get(f"/api/jobs/{job['id']}").json()["status"] == "queued"
    assert c.get("/api/runs", headers={"Origin": "https://evil.example"}).status_code == 200  # reads: CORS decides
    r = c.post(f"/api/jobs/{job['id']}/cancel", headers={"Origin": "http://testserver"})  # the dashboard itself
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    lab = make_client(cors_origins=("https://lab.example.org",))
    assert lab.post("/api/jobs", json=train_body(8), headers={"Origin": "https://lab.example.org"}).status_code == 201


def test_an_open_loopback_server_answers_only_loopback_host_names(make_client):
    opts, _ = serve_flags.serve_options(Namespace(host="127.0.0.1", token=None, public_reads=False, cors_origin=[],
                                               max_queued=100), environ={})
    assert set(opts["allowed_hosts"]) == {"localhost", "127.0.0.1", "::1"}
    c = make_client(allowed_hosts=opts["allowed_hosts"])
    for host in ("127.0.0.1:8000", "localhost:8000", "[::1]:8000", "localhost"):
        assert c.get("/api/health", headers={"Host": host}).status_code == 200, host
    for host in ("evil.example", "evil.example:8000", "127.0.0.1.evil.example"):  # a DNS-rebinding page
        r = c.get("/api/health", headers={"Host": host})
        assert r.status_code == 400 and r.json()["field"] == "host", host
    with_token, _ = serve_flags.serve_options(Namespace(host="0.0.0.0", token=TOKEN, public_reads=False, cors_origin=[],
                                                     max_queued=100), environ={})
    assert with_token["allowed_hosts"] == ()  # off loopback, the token guards it; any Host name


def test_a_token_in_the_page_url_is_not_written_to_the_access_log():
    import logging

    rec = logging.LogRecord("uvicorn.access", logging.INFO, "", 0, '%s - "%s %s HTTP/%s" %d',
                            ("127.0.0.1:5", "GET", f"/?token={TOKEN}&x=1", "1.1", 200), None)
    security.RedactToken().filter(rec)
    assert TOKEN not in rec.getMessage() and "token=***&x=1" in rec.getMessage()
