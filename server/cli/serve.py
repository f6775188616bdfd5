"""`htlab serve`: the API, the dashboard and the workers, in one command.

    htlab serve [--host 127.0.0.1] [--port 8000] [--db ./htlab.sqlite] [--workers N] [--executor local]
    htlab serve --executor ray [--ray-address ADDRESS]     # jobs as Ray tasks (docs/scaling.md)

Ctrl-C or SIGTERM stops the web server, then the workers: a training job is
checkpointed and requeued, and resumes when the server starts again.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import signal
import sqlite3
import sys
from pathlib import Path

from ..settings import Settings


def default_workers() -> int:
    """One worker per CPU this process may run on (a job alone uses them all, several share them; the
    workers run at a lower priority than the server, so the API still answers first)."""
    from ..executors.processes import default_workers as cpus

    return max(1, min(64, cpus()))


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("serve", help="start the API, the dashboard and the job workers",
                       description="Start the REST API (/api, OpenAPI at /docs), the dashboard (/) and the "
                                   "worker processes that run jobs. Ctrl-C stops everything it started.")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    p.add_argument("--db", type=Path, default=Path("htlab.sqlite"),
                   help="SQLite database (default ./htlab.sqlite); checkpoints go to <db>.d/")
    p.add_argument("--workers", type=int, default=default_workers(),
                   help=f"worker processes (default one per CPU: {default_workers()} here); a study, sweep or "
                        "search job's pieces run on every idle one")
    p.add_argument("--executor", choices=["local", "ray"], default="local",
                   help="where jobs run: local worker processes (default), or ray tasks (pip install 'htlab[ray]'; "
                        "--workers is then the number of jobs driven at once)")
    p.add_argument("--ray-address", metavar="ADDRESS",
                   help="with --executor ray: the Ray cluster to use (auto, HOST:6379, ray://HOST:10001); "
                        "default: start a local Ray instance (2 CPUs); see docs/scaling.md")
    p.add_argument("--checkpoint-every", type=int, default=100, metavar="EPISODES",
                   help="episodes between training checkpoints (default 100)")
    p.add_argument("--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"])
    from .serve_flags import add_serve_arguments

    add_serve_arguments(p)  # --token, --public-reads, --cors-origin, --max-queued
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from storage import Storage, StorageError

    from ..api.app import check_writable, create_app
    from ..executors import create_executor

    if not 1 <= args.workers <= 64:
        print("htlab serve: --workers: must be an integer in 1..64", file=sys.stderr)
        return 2
    if not 0 <= args.port <= 65535:
        print("htlab serve: --port: must be an integer in 0..65535", file=sys.stderr)
        return 2
    if args.checkpoint_every < 1:
        print("htlab serve: --checkpoint-every: must be an integer >= 1", file=sys.stderr)
        return 2
    from .serve_flags import serve_options

    guard, problem = serve_options(args)  # a token is needed off loopback
    if problem:
        print(f"htlab serve: {problem}", file=sys.stderr)
        return 2
    logging.basicConfig(level=getattr(logging, args.log_level.upper()),
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    settings = Settings(db_path=args.db, executor=args.executor, workers=args.workers,
                        checkpoint_every=args.checkpoint_every)
    settings = dataclasses.replace(settings, **guard)
    try:
        storage = Storage.open(settings.db_path)
        check_writable(storage)  # a read-only file or mount: say so now, not as a 503 on every write
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    except (StorageError, OSError, sqlite3.Error) as e:
        print(f"htlab serve: --db {args.db}: {e}", file=sys.stderr)
        return 2
    try:
        if args.ray_address and args.executor != "ray":
            raise ValueError("--ray-address needs --executor ray")
        options = {"address": args.ray_address} if args.executor == "ray" else {}
        executor = create_executor(args.executor, storage, settings, **options)
    except (RuntimeError, ValueError) as e:
        print(f"htlab serve: --executor: {e}", file=sys.stderr)
        return 2
    app = create_app(storage=storage, settings=settings, executor=executor)
    server = uvicorn.Server(uvicorn.Config(app, host=args.host, port=args.port, log_level=args.log_level,
                                           lifespan="on"))
    print(f"htlab: http://{args.host}:{args.port}  (db {settings.db_path}, {args.workers} {args.executor} "
          f"worker{'s' if args.workers != 1 else ''}; Ctrl-C stops)", file=sys.stderr, flush=True)

    # uvicorn restores the handlers it found after its graceful shutdown and re-raises the signal into
    # them: ours just record it, so the executor below is always stopped before we return.
    received: list[int] = []
    previous = {s: signal.signal(s, lambda sig, _f: received.append(sig)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.run()
    except SystemExit as e:  # uvicorn exits on start-up failures (port in use, ...)
        return int(e.code or 1)
    finally:
        executor.stop()
        storage.close()
        for s, h in previous.items():
            signal.signal(s, h)
    return 0 if server.started else 1
