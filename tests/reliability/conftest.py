"""Fixtures of the reliability tests. The helpers for a real `htlab serve` (Serve, drain, wait_for, ...)
are the server tests' own (tests/server/server_helpers.py), imported from there, not copied."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "server"))

from server_helpers import TestClient  # noqa: E402

from server.app import create_app  # noqa: E402
from server.settings import Settings  # noqa: E402
from storage import Storage  # noqa: E402


def pytest_configure(config):
    config.addinivalue_line("filterwarnings", "ignore:Using `httpx` with `starlette.testclient`")


@pytest.fixture(autouse=True)
def one_torch_thread():
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture
def settings(tmp_path) -> Settings:
    return Settings(db_path=tmp_path / "h.sqlite", checkpoint_every=16)


@pytest.fixture
def storage(settings):
    s = Storage(settings.db_path)
    yield s
    s.close()


@pytest.fixture
def make_client(storage, settings):
    """make_client(**settings overrides) -> a TestClient of an app with those settings (same database)."""
    import dataclasses

    clients = []

    def make(**overrides):
        c = TestClient(create_app(storage=storage, settings=dataclasses.replace(settings, **overrides)))
        c.__enter__()
        clients.append(c)
        return c

    yield make
    for c in clients:
        c.__exit__(None, None, None)


@pytest.fixture
def client(make_client):
    return make_client()
