"""The worker's Stopper under signals: a stop request made from a signal handler never deadlocks, and a
waiting worker wakes at once (server/jobs/context.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from server.jobs.context import Stopper

ROOT = Path(__file__).resolve().parents[2]

# The child's main thread keeps making requests (as a job's progress call does on a cancel flag) while the
# parent sends SIGTERM after SIGTERM: a handler that took a lock held by the interrupted request would hang.
CHILD = textwrap.dedent("""
    import sys, time
    from server.jobs.context import Stopper
    s = Stopper()
    s.install_signal_handlers()
    s.wait(0.0)  # the wake pipe exists, so every request writes to it as a worker's does
    print("ready", flush=True)
    end = time.monotonic() + float(sys.argv[1])
    n = 0
    while time.monotonic() < end:
        s.request("cancel")
        s.wait(0.0)
        n += 1
    print(s.reason, n, flush=True)
""")


def test_requests_from_signal_handlers_never_deadlock():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-c", CHILD, "3"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env)
    try:
        assert p.stdout.readline().strip() == "ready"
        sent, end = 0, time.monotonic() + 2.5
        while time.monotonic() < end and p.poll() is None:
            os.kill(p.pid, signal.SIGTERM)
            sent += 1
            time.sleep(0.0005)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0, f"exit {p.returncode}: {err[-600:]}"
    reason, n = out.split()
    assert reason == "shutdown", out
    assert sent > 100 and int(n) > 100


def test_wait_wakes_on_a_request_and_sleeps_otherwise():
    s = Stopper()
    t0 = time.monotonic()
    s.wait(0.2)
    assert time.monotonic() - t0 >= 0.19 and s.reason is None
    signal.signal(signal.SIGALRM, lambda *_: s.request("shutdown"))
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.1)
        t0 = time.monotonic()
        s.wait(30.0)
        assert time.monotonic() - t0 < 10.0 and s.reason == "shutdown"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)


def test_a_cleared_cancel_leaves_no_pending_wake():
    s = Stopper()
    s.wait(0.0)
    s.request("cancel")
    s.clear_cancel()
    assert s.reason is None
    t0 = time.monotonic()
    s.wait(0.2)
    assert time.monotonic() - t0 >= 0.19
    s.request("shutdown")
    s.request("cancel")  # a shutdown is never downgraded
    assert s.reason == "shutdown"
