"""The flags of `htlab serve` that decide who may use the server, and their checks."""

from __future__ import annotations

import os
import re

from ..api.security import check_bind

ORIGIN = re.compile(r"^https?://[A-Za-z0-9.\-\[\]:]+$")


def add_serve_arguments(p) -> None:
    """The flags of `htlab serve` that decide who may use the server."""
    p.add_argument("--token", default=None, metavar="TOKEN",
                   help="API token required as 'Authorization: Bearer TOKEN' (default: $HTLAB_TOKEN); needed to "
                        "bind anything but loopback. Prefer the environment variable: arguments show in ps")
    p.add_argument("--public-reads", action="store_true",
                   help="with a token, leave GET requests under /api open to anyone (writes still need it)")
    p.add_argument("--cors-origin", action="append", default=[], metavar="ORIGIN",
                   help="allow cross-origin requests from ORIGIN (e.g. https://lab.example.org); repeatable; "
                        "default: CORS off")
    p.add_argument("--max-queued", type=int, default=100, metavar="N",
                   help="POST /api/jobs answers 429 (Retry-After) while N jobs are queued (default 100)")


def serve_options(args, environ=None) -> tuple[dict, str | None]:
    """Settings fields from those flags, or the one-line reason they are refused."""
    env = os.environ if environ is None else environ
    token = getattr(args, "token", None)
    if token is None:
        token = env.get("HTLAB_TOKEN") or None
    if token is not None:
        token = token.strip() or None
    problem = check_bind(args.host, token)
    if problem:
        return {}, problem
    max_queued = getattr(args, "max_queued", 100)
    if not 1 <= max_queued <= 1_000_000:
        return {}, "--max-queued: must be an integer in 1..1000000"
    origins = []
    for o in getattr(args, "cors_origin", None) or []:
        o = o.strip().rstrip("/")
        if not ORIGIN.match(o):
            return {}, f"--cors-origin: must be scheme://host[:port] (no path), got {o!r}"
        origins.append(o)
    hosts = () if token else tuple(sorted({"localhost", "127.0.0.1", "::1", args.host.strip().strip("[]").lower()}))
    return {"token": token, "public_reads": bool(getattr(args, "public_reads", False)),
            "cors_origins": tuple(origins), "max_queued": max_queued, "allowed_hosts": hosts}, None
