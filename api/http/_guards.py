"""Request guards: a pure ASGI middleware that refuses bad requests before any body is read.

In this order, for every HTTP request:

1. ``Host`` must be one of the trusted hosts (``Settings.trusted_hosts``,
   with Starlette's ``TrustedHostMiddleware`` rules: exact names, ``*.domain``
   wildcards, ``*`` for any): a DNS-rebinding page cannot reach the service
   under a name of its own (400, JSON ``{"detail": ...}`` like every other
   error).
2. A write method (POST, PUT, PATCH, DELETE) from a browser page of another
   origin is refused (403): the ``Origin`` header, when sent, must name the
   server's own host, so cross-origin "simple" requests (text/plain or form
   bodies, which need no CORS preflight) cannot start work, whatever the
   mode. ``Origin: null`` (sandboxed pages, files) is refused too.
3. For a route that needs a key (writes; reads when ``require_key_for_reads``)
   the ``Authorization`` header is checked now (401/403), so an anonymous
   caller cannot make the server read, let alone parse, a body.
4. A route with a JSON body gets at most ``max_json_bytes``: a larger
   ``Content-Length`` is a 413 at once, and the bytes actually received are
   counted while they stream in (413 past the limit, whatever was declared).
5. Every body chunk must arrive within ``body_timeout_s`` (408), so a client
   sending a byte every few seconds cannot hold a request open forever.

The routes keep their own dependencies (the source of truth for OpenAPI and
for callers that bypass this middleware, e.g. ``app.router`` in tests).
"""

from __future__ import annotations

import asyncio
import re
from collections import OrderedDict
from urllib.parse import urlsplit

from fastapi import HTTPException
from fastapi.routing import APIRoute
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import Headers
from starlette.responses import JSONResponse
from starlette.routing import Match
from starlette.types import ASGIApp, Receive, Scope, Send

from api.core import DataDirBusy
from api.store import Principal

from ._deps import (
    PRINCIPAL_KEY,
    app_settings,
    check_principal,
    require_read,
    require_write,
    services,
)

DATA_DIR_BUSY = "another impactlab server is using this data directory"
OPEN = Principal(key_id=None, scope="open")  # a write without a key in open mode

WRITE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
_SETTINGS_KEY = "impactlab.settings"
_DEFAULT_PORTS = {"http": "80", "https": "443", "ws": "80", "wss": "443"}
_HOST_RE = re.compile(r"(?P<host>\[(?P<ipv6>[0-9A-Fa-f:.]+)\]|[^\s:/@\[\]]+)(?::[0-9]{1,5})?")
_ROUTE_CACHE_SIZE = 4096  # (method, path) -> route, most recent kept
INVALID_HOST = ("invalid Host header: this server answers only to its trusted hosts "
                "(trusted_hosts; `impactlab serve --trusted-host NAME`)")


class HostRule:
    """Which ``Host`` headers a server answers to (Starlette's ``TrustedHostMiddleware`` rules).

    ``patterns`` are host names or IP literals (an IPv6 literal with or
    without brackets), ``*.domain`` (any sub-domain) or ``*`` (any host).
    The port is not compared.
    """

    def __init__(self, patterns) -> None:
        patterns = [str(p).lower() for p in patterns]
        for pattern in patterns:
            if "*" in pattern[1:] or (pattern.startswith("*") and pattern != "*"
                                      and not pattern.startswith("*.")):
                raise ValueError(f"`trusted_hosts` patterns must be names or '*.domain', "
                                 f"got {pattern!r}")
        self.any = "*" in patterns
        self.exact = frozenset(f"[{p}]" if ":" in p and not p.startswith("[") else p
                               for p in patterns if not p.startswith("*"))
        self.suffixes = tuple(p[1:] for p in patterns if p.startswith("*."))

    def allows(self, host_header: str | None) -> bool:
        """Whether a request's ``Host`` header names a trusted host."""
        if self.any:
            return True
        match = _HOST_RE.fullmatch(host_header or "")
        if match is None:
            return False
        host = match["host"].lower()
        return host in self.exact or (bool(self.suffixes) and host.endswith(self.suffixes))


class BodyTooLarge(HTTPException):
    """A JSON body over ``max_json_bytes`` (413)."""

    def __init__(self, limit_bytes: int) -> None:
        super().__init__(413, detail=f"the JSON body exceeds this server's limit of "
                                     f"{limit_bytes} bytes (max_json_bytes)")


class BodyTimeout(HTTPException):
    """A body whose next chunk did not arrive within ``body_timeout_s`` (408)."""

    def __init__(self, timeout_s: float) -> None:
        super().__init__(408, detail=f"the request body stalled: no data for {timeout_s:g} s "
                                     "(body_timeout_s)")


def _needs(route: APIRoute) -> set[str]:
    """The key requirements ("read", "write") among a route's dependencies."""
    found, pending = set(), list(route.dependant.dependencies)
    while pending:
        dependant = pending.pop()
        if dependant.call is require_write:
            found.add("write")
        elif dependant.call is require_read:
            found.add("read")
        pending.extend(dependant.dependencies)
    return found


def _authority(netloc: str, scheme: str) -> str:
    """``host[:port]`` lower-cased, without the scheme's default port."""
    netloc = netloc.lower().rsplit("@", 1)[-1]
    host, sep, port = netloc.rpartition(":")
    if sep and "]" not in port and port == _DEFAULT_PORTS.get(scheme, ""):
        return host
    return netloc


def cross_origin(headers: Headers, scheme: str) -> str | None:
    """Why a write is cross-origin (None when it is not, or no Origin was sent)."""
    origin = headers.get("origin")
    if origin is None:
        if headers.get("sec-fetch-site") in ("cross-site", "same-site"):
            return "a write from another site (Sec-Fetch-Site) is refused"
        return None
    if origin.strip().lower() == "null":
        return "a write from an opaque origin (Origin: null) is refused"
    parts = urlsplit(origin.strip())
    own = _authority(headers.get("host", ""), scheme)
    if not parts.netloc or _authority(parts.netloc, parts.scheme) != own:
        return (f"cross-origin write refused: Origin {origin[:200]!r} is not this server "
                f"({own!r})")
    return None


class RequestGuards:
    """The guards above as ASGI middleware.

    ``app.add_middleware(RequestGuards, routes=...)``: ``routes`` are the
    API's routes (``APIRouter.routes``), matched to find a request's key
    requirement and whether it has a JSON body.
    """

    def __init__(self, app: ASGIApp, routes=()) -> None:
        self.app = app
        self.routes = [route for route in routes if isinstance(route, APIRoute)]
        self._host_rules: dict[tuple[str, ...], HostRule] = {}
        self._needs: dict[int, set[str]] = {}
        self._routes_seen: OrderedDict[tuple[str, str], APIRoute | None] = OrderedDict()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        settings = app_settings(scope["app"])
        hosts = tuple(settings.trusted_hosts)
        rule = self._host_rules.get(hosts)
        if rule is None:
            rule = self._host_rules[hosts] = HostRule(hosts)
        if not rule.any and not rule.allows(_header(scope, b"host")):
            await JSONResponse({"detail": INVALID_HOST}, status_code=400)(scope, receive, send)
            return
        scope[_SETTINGS_KEY] = settings
        await self._checked(scope, receive, send)

    def _route(self, scope: Scope) -> APIRoute | None:
        """The API route a request goes to (remembered per method and path)."""
        key = (scope["method"], scope["path"])
        try:
            route = self._routes_seen[key]
        except KeyError:
            route = None
            for candidate in self.routes:
                match, _ = candidate.matches(scope)
                if match == Match.FULL:
                    route = candidate
                    break
            self._routes_seen[key] = route
            if len(self._routes_seen) > _ROUTE_CACHE_SIZE:
                self._routes_seen.popitem(last=False)
        return route

    async def _checked(self, scope: Scope, receive: Receive, send: Send) -> None:
        settings = scope[_SETTINGS_KEY]
        method = scope["method"]
        route = None
        if method in WRITE_METHODS:
            headers = Headers(scope=scope)
            reason = cross_origin(headers, scope.get("scheme", "http"))
            if reason is not None:
                await JSONResponse({"detail": reason}, status_code=403)(scope, receive, send)
                return
            route = self._route(scope)
        elif settings.require_key_for_reads and method not in ("GET", "HEAD", "OPTIONS"):
            route = self._route(scope)
        if route is not None:
            headers = Headers(scope=scope)
            needs = self._needs.get(id(route))
            if needs is None:
                needs = self._needs[id(route)] = _needs(route)
            needed = "write" if "write" in needs else "read" if "read" in needs else None
            if needed is not None and (needed == "write" or settings.require_key_for_reads):
                authorization = headers.get("authorization")
                try:
                    if authorization is None and needed == "write" and settings.open_mode:
                        principal = OPEN  # nothing to look up: no thread hop
                    else:
                        principal = await run_in_threadpool(self._authorize, scope["app"],
                                                            settings, authorization, needed)
                    scope[PRINCIPAL_KEY] = (needed, principal)  # the route's dependency reuses it
                except HTTPException as refusal:
                    await JSONResponse({"detail": refusal.detail}, status_code=refusal.status_code,
                                       headers=refusal.headers)(scope, receive, send)
                    return
                except DataDirBusy:
                    await JSONResponse({"detail": DATA_DIR_BUSY}, status_code=503,
                                       headers={"Retry-After": "30"})(scope, receive, send)
                    return
            if route.body_field is not None:
                declared = headers.get("content-length", "")
                if declared.isdigit() and int(declared) > settings.max_json_bytes:
                    error = BodyTooLarge(settings.max_json_bytes)
                    await JSONResponse({"detail": error.detail},
                                       status_code=413)(scope, receive, send)
                    return
                receive = _limited(receive, settings.max_json_bytes, settings.body_timeout_s)
                await self.app(scope, receive, send)
                return
        await self.app(scope, _limited(receive, None, settings.body_timeout_s), send)

    @staticmethod
    def _authorize(app, settings, authorization: str | None, needed: str):
        store, _ = services(app, settings)
        return check_principal(store, settings, authorization, needed)


def _header(scope: Scope, name: bytes) -> str | None:
    """One request header (the first of that name), decoded as Latin-1."""
    for key, value in scope["headers"]:
        if key == name:
            return value.decode("latin-1")
    return None


def _limited(receive: Receive, limit_bytes: int | None, timeout_s: float) -> Receive:
    """``receive`` with the body counted (413 past ``limit_bytes``) and each chunk timed.

    Once the body is complete, later calls (a response waiting for the
    client to disconnect) pass through untimed.
    """
    received, complete = 0, False

    async def guarded() -> dict:
        nonlocal received, complete
        if complete:
            return await receive()
        try:
            message = await asyncio.wait_for(receive(), timeout_s)
        except asyncio.TimeoutError:
            raise BodyTimeout(timeout_s) from None
        if message["type"] == "http.request":
            received += len(message.get("body", b""))
            if limit_bytes is not None and received > limit_bytes:
                raise BodyTooLarge(limit_bytes)
            complete = not message.get("more_body", False)
        else:
            complete = True
        return message

    return guarded
