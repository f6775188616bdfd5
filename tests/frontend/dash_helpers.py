"""Helpers of the dashboard tests: a real `htlab serve` subprocess, the console / network watch, screenshots."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
SCREENSHOTS = Path(__file__).parent / "screenshots"
VIEWPORT = {"width": 1280, "height": 800}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """`htlab serve` in a subprocess; `get`/`post` talk JSON to it."""

    def __init__(self, tmp: Path, workers: int = 2):
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.db = tmp / "dash.sqlite"
        exe = Path(sys.executable).with_name("htlab")
        cmd = [str(exe)] if exe.exists() else [sys.executable, "-c",
                                                "import sys; from server.cli import main; sys.exit(main())"]
        self.log = open(tmp / "serve.log", "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [*cmd, "serve", "--port", str(self.port), "--db", str(self.db), "--workers", str(workers),
             "--log-level", "warning"],
            stdout=self.log, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        deadline = time.time() + 60
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(f"htlab serve exited with {self.proc.returncode}: {self.log_text()}")
            with contextlib.suppress(OSError):
                if self.get("/api/health")["status"] == "ok":
                    break
            if time.time() > deadline:
                self.stop()
                raise RuntimeError(f"htlab serve did not come up: {self.log_text()}")
            time.sleep(0.2)

    def log_text(self) -> str:
        self.log.flush()
        return Path(self.log.name).read_text()[-4000:]

    def request(self, method: str, path: str, body=None):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.base + path, data=data, method=method,
                                     headers={"Content-Type": "application/json"} if data else {})
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                text = r.read().decode()
                return json.loads(text) if r.headers.get_content_type() == "application/json" else text
        except urllib.error.HTTPError as e:
            raise AssertionError(f"{method} {path}: {e.code} {e.read().decode()[:500]}") from None

    def get(self, path: str):
        return self.request("GET", path)

    def post(self, path: str, body):
        return self.request("POST", path, body)

    def wait_job(self, job_id: int, timeout: float = 90) -> dict:
        deadline = time.time() + timeout
        while time.time() < deadline:
            j = self.get(f"/api/jobs/{job_id}")
            if j["status"] in ("succeeded", "failed", "cancelled"):
                return j
            time.sleep(0.25)
        raise AssertionError(f"job {job_id} did not finish in {timeout}s: {j}")

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self.log.close()


def tiny_train(preset: str = "fig4-nh1", seed: int = 0, episodes: int = 30, trials: int = 60, label: str | None = None):
    body = {"kind": "train", "preset": preset, "seed": seed, "episodes": episodes, "horizon": 10,
            "evaluation": {"trials": trials}}
    if label:
        body["label"] = label
    return body


class Watch:
    """Console errors, page errors and requests that leave the server, collected for the test's end."""

    def __init__(self, base: str):
        self.base = base
        self.errors: list[str] = []
        self.external: list[str] = []
        self.allowed: list[re.Pattern] = []

    def allow(self, pattern: str):
        """Expect console errors matching `pattern` (e.g. the 422 of a deliberately invalid form)."""
        self.allowed.append(re.compile(pattern))

    def on_console(self, msg):
        if msg.type == "error":
            self.errors.append(f"console: {msg.text} @ {msg.location.get('url', '')}")

    def on_request(self, req):
        url = req.url
        if not (url.startswith(self.base + "/") or url == self.base or url.startswith(("blob:", "data:"))):
            self.external.append(url)

    def problems(self) -> list[str]:
        errs = [e for e in self.errors if not any(p.search(e) for p in self.allowed)]
        return errs + [f"request left localhost: {u}" for u in self.external]


def shot(page, name: str, at: str | None = None):
    """A 1280x800 screenshot for a person to look at: from the top of the page, or with `at` at the top."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    if at:
        page.eval_on_selector(at, "el => window.scrollTo(0, el.getBoundingClientRect().top + window.scrollY - 64)")
    else:
        page.evaluate("window.scrollTo(0, 0)")
    page.wait_for_timeout(350)  # let transitions and Plotly's resize settle
    page.screenshot(path=str(SCREENSHOTS / f"{name}.png"))


def tab_to(page, predicate_js: str, limit: int = 400) -> None:
    """Press Tab until the focused element satisfies `predicate_js` (a function of the element)."""
    for _ in range(limit):
        page.keyboard.press("Tab")
        if page.evaluate(f"(({predicate_js}))(document.activeElement)"):
            return
    raise AssertionError(f"Tab never reached {predicate_js}")
