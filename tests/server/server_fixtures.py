"""Fixtures shared by the server and reliability tests (imported into both conftests):
a fresh database per test, and one torch thread like the workers use."""

from __future__ import annotations

import pytest

from server.settings import Settings
from storage import Storage


def pytest_configure(config):
    # fastapi.testclient still works on httpx; starlette only nags about a future httpx2
    config.addinivalue_line("filterwarnings", "ignore:Using `httpx` with `starlette.testclient`")


@pytest.fixture(autouse=True)
def one_torch_thread(one_torch_thread):
    """tests/conftest.py's one_torch_thread, for every server and reliability test."""
    yield


@pytest.fixture
def settings(tmp_path) -> Settings:
    return Settings(db_path=tmp_path / "h.sqlite", checkpoint_every=16)


@pytest.fixture
def storage(settings):
    s = Storage(settings.db_path)
    yield s
    s.close()


# Ray starts its worker processes at nice 15, far below the suite's other pytest processes (nice 0): with
# two of those busy on 2 cores a 14 s Ray test took minutes and timed out (CI at 6121a2a, TEST_JOBS=3).
# The tests' tasks compete as equals; a task still lowers itself to Settings.worker_nice (RayApp: 0).
SAME_PRIORITY = {"worker_niceness": 0}


@pytest.fixture(scope="module")
def ray_instance():
    """A local Ray instance for one test module (its own: address "local" never joins another's)."""
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        ray.shutdown()
    ray.init(address="local", num_cpus=2, include_dashboard=False, object_store_memory=200 * 1024**2,
             log_to_driver=False, _system_config=SAME_PRIORITY)
    yield ray
    ray.shutdown()
