"""Fixtures of the reliability tests. The helpers for a real `htlab serve` (Serve, drain, wait_for, ...)
are the server tests' own (tests/server/server_helpers.py), imported from there, not copied."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "server"))

import server_fixtures  # noqa: E402
from server_helpers import TestClient  # noqa: E402

from server.api.app import create_app  # noqa: E402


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


# The shared fixtures and hook (tests/server/server_fixtures.py): pytest finds them by name here.
pytest_configure = server_fixtures.pytest_configure
one_torch_thread = server_fixtures.one_torch_thread
settings = server_fixtures.settings
storage = server_fixtures.storage
