"""The suite's own rule (tests/conftest.py): under `make test` (HTLAB_FULL_SUITE=1) a skipped test or a
module skipped at import is a failure; run by hand, a skip stays a skip."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
PLANTED = {"test_skip_in_test.py": "import pytest\n\ndef test_x():\n    pytest.skip('planted')\n",
           "test_skip_at_import.py": "import pytest\npytest.importorskip('no_such_module')\n\n"
                                     "def test_y():\n    pass\n"}
# pytest's exit codes: by hand 0, or 5 (no test ran) for a module skipped whole; under make test 1 (a test
# failed), or 2 (a collection error)
CODES = {"test_skip_in_test.py": (0, 1), "test_skip_at_import.py": (5, 2)}


def run(tmp_path: Path, name: str, full: bool, workers: int = 0) -> subprocess.CompletedProcess:
    (tmp_path / name).write_text(PLANTED[name])
    (tmp_path / "pytest.ini").write_text("[pytest]\n")
    env = {k: v for k, v in os.environ.items() if k != "HTLAB_FULL_SUITE"}
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), env.get("PYTHONPATH", "")])
    if full:
        env["HTLAB_FULL_SUITE"] = "1"
    xdist = ["-n", str(workers), "--dist", "loadgroup"] if workers else []
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "conftest",
                           "-c", str(tmp_path / "pytest.ini"), *xdist, str(tmp_path / name)],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)


@pytest.mark.parametrize("name", sorted(PLANTED))
def test_a_skip_fails_under_make_test_and_skips_by_hand(tmp_path, name):
    by_hand = run(tmp_path, name, full=False)
    hand_code, strict_code = CODES[name]
    assert by_hand.returncode == hand_code and "1 skipped" in by_hand.stdout, by_hand.stdout + by_hand.stderr
    strict = run(tmp_path, name, full=True)
    assert strict.returncode == strict_code and "HTLAB_FULL_SUITE=1" in strict.stdout, strict.stdout + strict.stderr
    assert "skipped" not in strict.stdout.splitlines()[-1]
    # as make test runs it: in pytest-xdist worker processes, whose reports the hook rewrites the same way
    # (xdist ends a worker's collection error with exit code 1, not 2: a failure either way)
    xdist = run(tmp_path, name, full=True, workers=2)
    assert xdist.returncode == min(strict_code, 1) and "HTLAB_FULL_SUITE=1" in xdist.stdout, xdist.stdout + xdist.stderr
    assert "skipped" not in xdist.stdout.splitlines()[-1]
