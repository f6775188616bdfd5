"""FastAPI dependencies: the storage and settings the app was created with."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from storage import Storage

from ..settings import Settings


def get_storage(request: Request) -> Storage:
    return request.app.state.storage


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


StorageDep = Annotated[Storage, Depends(get_storage)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
