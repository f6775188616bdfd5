"""Fixtures for the server tests: a fresh database and the app behind a test client.
Helpers (drain, wait_for, ...) live in server_helpers.py."""

from __future__ import annotations

import pytest
import server_fixtures  # noqa: E402
from server_helpers import TestClient

from server.api.app import create_app


@pytest.fixture
def client(storage, settings):
    with TestClient(create_app(storage=storage, settings=settings)) as c:
        yield c


# The shared fixtures and hook (tests/server/server_fixtures.py): pytest finds them by name here.
pytest_configure = server_fixtures.pytest_configure
one_torch_thread = server_fixtures.one_torch_thread
ray_instance = server_fixtures.ray_instance
settings = server_fixtures.settings
storage = server_fixtures.storage
