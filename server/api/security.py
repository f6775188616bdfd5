"""Who may do what, and what a browser may load.

* Binding: 127.0.0.1 by default; any other address needs an API token (`check_bind`).
* `AuthMiddleware`: with a token set, every mutating request (any method but GET, HEAD and
  OPTIONS) needs `Authorization: Bearer <token>`, and so does every read under /api unless
  `public_reads` is set. Reads also accept the token in the `htlab_token` cookie, which the
  dashboard sets so that plain CSV download links work; a cookie never authorises a write.
  Tokens are compared in constant time (`hmac.compare_digest`). The static dashboard,
  /docs and /openapi.json stay open: they hold no data. With no token (the default,
  loopback only) everything is open.
* `OriginMiddleware`: writes from another site's pages are refused (403); an open loopback server
  answers only to loopback Host names (no DNS rebinding).
* `SecurityHeadersMiddleware`: a Content-Security-Policy that allows no external origin
  (inline scripts of the dashboard's index.html are allowed by their sha256 hash), nosniff,
  no referrer, no framing.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import ipaddress
import re
from pathlib import Path
from urllib.parse import unquote

from starlette.responses import JSONResponse

SAFE_METHODS = ("GET", "HEAD", "OPTIONS")
TOKEN_MIN_LENGTH = 16
TOKEN_COOKIE = "htlab_token"
PROTECTED_READS = "/api"  # prefix of the paths whose reads need the token (unless public_reads)
HOW_TO_MAKE_A_TOKEN = "python -c 'import secrets; print(secrets.token_urlsafe(32))'"


def is_loopback(host: str) -> bool:
    h = host.strip().strip("[]").lower()
    if h == "localhost":
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False  # a host name other than localhost: it may resolve to anything


def check_bind(host: str, token: str | None) -> str | None:
    """None if serving `host` with `token` is allowed, else the one-line reason it is not."""
    if token is not None and len(token) < TOKEN_MIN_LENGTH:
        return f"--token: must be at least {TOKEN_MIN_LENGTH} characters (make one with {HOW_TO_MAKE_A_TOKEN})"
    if token is None and not is_loopback(host):
        return (f"--host {host}: binding an address other than loopback needs an API token: "
                f"pass --token or set HTLAB_TOKEN (make one with {HOW_TO_MAKE_A_TOKEN})")
    return None


def token_matches(given: str | None, token: str) -> bool:
    if given is None:
        return False
    return hmac.compare_digest(given.encode("utf-8", "surrogateescape"), token.encode("utf-8"))


def _header(scope, name: bytes) -> str | None:
    for k, v in scope.get("headers", ()):
        if k == name:
            return v.decode("latin-1")
    return None


def bearer(scope) -> str | None:
    h = _header(scope, b"authorization")
    if h is None:
        return None
    scheme, _, value = h.strip().partition(" ")
    return value.strip() if scheme.lower() == "bearer" else None


def cookie_token(scope) -> str | None:
    raw = _header(scope, b"cookie")
    if not raw:
        return None
    for part in raw.split(";"):
        k, _, v = part.strip().partition("=")
        if k == TOKEN_COOKIE:
            return unquote(v)
    return None


def _hostname(netloc: str) -> str:
    netloc = netloc.strip().lower()
    if netloc.startswith("["):
        return netloc[1:].split("]", 1)[0]
    return netloc.rsplit(":", 1)[0] if netloc.count(":") == 1 else netloc


class OriginMiddleware:
    """Writes from another site are refused (403), token or not: a page elsewhere must not cancel jobs by
    posting a form to a lab server it cannot read. A write with an Origin header must come from the server's
    own origin or one allowed by --cors-origin (clients that are not browsers send no Origin).

    With `allowed_hosts` (what `htlab serve` sets when it serves loopback without a token), requests whose
    Host is not one of them are refused (400): a DNS-rebinding page cannot talk to the open local server."""

    def __init__(self, app, cors_origins: tuple[str, ...] = (), allowed_hosts: tuple[str, ...] = ()):
        self.app, self.cors_origins, self.allowed_hosts = app, set(cors_origins), {h.lower() for h in allowed_hosts}

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        host = _header(scope, b"host") or ""
        if self.allowed_hosts and _hostname(host) not in self.allowed_hosts:
            allowed = ", ".join(sorted(self.allowed_hosts))
            return await _refuse(scope, receive, send, 400, "host",
                                 f"host: {host[:80]!r} is not served here (allowed: {allowed})")
        origin = _header(scope, b"origin")
        if scope["method"].upper() not in SAFE_METHODS and origin is not None and origin not in self.cors_origins:
            same = origin.lower().split("://", 1)[-1] == host.lower()
            if not same:
                return await _refuse(scope, receive, send, 403, "origin",
                                     f"origin: writes from {origin[:80]!r} are refused (allow an origin with "
                                     "htlab serve --cors-origin)")
        return await self.app(scope, receive, send)


async def _refuse(scope, receive, send, status: int, field: str, detail: str) -> None:
    await JSONResponse({"detail": detail, "field": field}, status_code=status)(scope, receive, send)


class AuthMiddleware:
    def __init__(self, app, token: str | None, public_reads: bool = False):
        self.app, self.token, self.public_reads = app, token, public_reads

    def allowed(self, scope) -> tuple[bool, str]:
        method, path = scope["method"].upper(), scope.get("path", "")
        if method not in SAFE_METHODS:
            return token_matches(bearer(scope), self.token), "a write"
        if method == "OPTIONS" or self.public_reads or not _under(path, PROTECTED_READS):
            return True, ""
        ok = token_matches(bearer(scope), self.token) or token_matches(cookie_token(scope), self.token)
        return ok, "a read"

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or self.token is None:
            return await self.app(scope, receive, send)
        ok, what = self.allowed(scope)
        if ok:
            return await self.app(scope, receive, send)
        given = bearer(scope) is not None
        detail = (f"authorization: the API token is wrong ({what} needs Authorization: Bearer <token>)" if given
                  else f"authorization: {what} on this server needs the API token (Authorization: Bearer <token>)")
        resp = JSONResponse({"detail": detail, "field": "authorization"}, status_code=401,
                            headers={"WWW-Authenticate": 'Bearer realm="htlab"'})
        await resp(scope, receive, send)


def _under(path: str, prefix: str) -> bool:
    return path == prefix or path.startswith(prefix + "/")


# ---------------------------------------------------------------------------- headers
INLINE_SCRIPT = re.compile(r"<script(?![^>]*\bsrc=)[^>]*>(.*?)</script>", re.S | re.I)


def script_hashes(html: str) -> list[str]:
    """CSP sources for the inline <script> blocks of a page: 'sha256-...' of each one's text."""
    return [f"'sha256-{base64.b64encode(hashlib.sha256(m.encode()).digest()).decode()}'"
            for m in INLINE_SCRIPT.findall(html)]


def csp(script_extra: list[str] | tuple[str, ...] = ()) -> str:
    """Same origin only. Styles may be inline (plotly.js and Swagger UI set style attributes);
    scripts only from this server, plus the hashed inline blocks."""
    script = " ".join(["'self'", *script_extra])
    return ("default-src 'self'; "
            f"script-src {script}; "
            "style-src 'self' 'unsafe-inline'; "
            "img-src 'self' data: blob:; "
            "font-src 'self' data:; "
            "connect-src 'self'; "
            "worker-src 'self' blob:; "
            "object-src 'none'; "
            "base-uri 'none'; "
            "form-action 'self'; "
            "frame-ancestors 'none'")


class PageHashes:
    """The hashes of index.html's inline scripts, recomputed when the file changes."""

    def __init__(self, index: Path):
        self.index, self._mtime, self._hashes = index, None, []

    def get(self) -> list[str]:
        try:
            m = self.index.stat().st_mtime_ns
        except OSError:
            return []
        if m != self._mtime:
            self._hashes = script_hashes(self.index.read_text(encoding="utf-8", errors="replace"))
            self._mtime = m
        return self._hashes


class SecurityHeadersMiddleware:
    def __init__(self, app, page_hashes: PageHashes | None = None):
        self.app, self.page_hashes = app, page_hashes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def send_with_headers(msg):
            if msg["type"] == "http.response.start":
                headers = list(msg.get("headers", []))
                have = {k.lower() for k, _ in headers}
                extra = self.page_hashes.get() if self.page_hashes is not None else []
                for k, v in ((b"content-security-policy", csp(extra)),
                             (b"x-content-type-options", "nosniff"),
                             (b"referrer-policy", "no-referrer"),
                             (b"x-frame-options", "DENY"),
                             (b"cross-origin-opener-policy", "same-origin"),
                             (b"cross-origin-resource-policy", "same-origin")):
                    if k not in have:
                        headers.append((k, v.encode("latin-1")))
                msg = {**msg, "headers": headers}
            await send(msg)

        return await self.app(scope, receive, send_with_headers)


class RedactToken:
    """A logging filter: `token=...` in logged request lines (uvicorn's access log of `/?token=...`)
    becomes `token=***`."""

    PATTERN = re.compile(r"([?&]token=)[^&\s\"]*")

    def filter(self, record) -> bool:
        if record.args and isinstance(record.args, tuple):
            record.args = tuple(self.PATTERN.sub(r"\1***", a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.msg, str):
            record.msg = self.PATTERN.sub(r"\1***", record.msg)
        return True


def redact_access_log() -> None:
    import logging

    lg = logging.getLogger("uvicorn.access")
    if not any(isinstance(f, RedactToken) for f in lg.filters):
        lg.addFilter(RedactToken())
