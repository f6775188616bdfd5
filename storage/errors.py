"""Storage's exception, apart from the modules that raise it (db.py and migrations.py both do)."""


class StorageError(RuntimeError):
    """The database cannot be opened or written (missing directory, read-only file, newer schema, ...)."""
