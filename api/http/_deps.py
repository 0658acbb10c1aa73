"""FastAPI dependencies: settings, the store (recovered once), jobs, auth."""

from __future__ import annotations

import logging
import threading
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from api.core import Settings, get_settings
from api.jobs import JobRunner
from api.store import (ORPHAN_GRACE_S, Principal, TrialStore, acquire_server_lock, authenticate,
                       count_keys, recover_store, release_server_lock)

log = logging.getLogger("impactlab.api")

bearer = HTTPBearer(
    auto_error=False,
    description="API key from `impactlab keys create --scope read|write`.",
)

_lock = threading.Lock()
ANONYMOUS = Principal(key_id=None, scope="anonymous")
PRINCIPAL_KEY = "impactlab.principal"  # (needed, Principal) set by the request guards


def app_settings(app) -> Settings:
    """The settings an app's routes see (``get_settings`` or its override)."""
    return app.dependency_overrides.get(get_settings, get_settings)()


_resolved: dict = {}  # data_dir as configured -> its resolved path (a syscall per component)


def _data_key(settings: Settings) -> str:
    """The key of ``settings.data_dir`` in ``app.state.services``: the resolved path (once)."""
    data_dir = settings.data_dir
    if not data_dir.is_absolute():  # relative to the working directory, which may change
        return str(data_dir.resolve())
    key = _resolved.get(data_dir)
    if key is None:
        key = _resolved[data_dir] = str(data_dir.resolve())
    return key


def _service(request: Request, settings: Settings) -> tuple[TrialStore, JobRunner]:
    return services(request.app, settings)


def services(app, settings: Settings) -> tuple[TrialStore, JobRunner]:
    """The store and job runner of ``settings.data_dir`` in this app, made once.

    The first use takes the data directory's server lock (:class:`DataDirBusy`,
    503, while another server holds it), recovers the store after a crash
    (keeping young orphan directories a live writer may still be filling),
    fails the jobs a previous server left running and queues again those it
    left queued.
    """
    services = app.state.services
    key = _data_key(settings)
    with _lock:
        if key not in services:
            acquire_server_lock(settings.data_dir)
            try:
                store = TrialStore(settings.data_dir)
                for action in recover_store(store, orphan_grace_s=ORPHAN_GRACE_S):
                    log.warning("store recovery: %s", action)
                runner = JobRunner(store, settings)
                failed, requeued = runner.resume()
            except BaseException:
                release_server_lock(settings.data_dir)
                raise
            for job_id in failed:
                log.warning("job %s was interrupted by a server restart", job_id)
            for job_id in requeued:
                log.warning("job %s left queued by the previous server runs now", job_id)
            app.state.locks = [*getattr(app.state, "locks", []), settings.data_dir]
            services[key] = (store, runner)
            if settings.open_mode:
                log.warning("OPEN MODE: writes are accepted WITHOUT an API key (data dir %s)", key)
        return services[key]


async def _services_async(request: Request) -> tuple[TrialStore, JobRunner]:
    """:func:`services` without a thread hop once they exist (the first use does I/O)."""
    settings = app_settings(request.app)
    made = request.app.state.services.get(_data_key(settings))
    if made is not None:
        return made
    return await run_in_threadpool(services, request.app, settings)


async def get_store(request: Request) -> TrialStore:
    """The trial store of the configured data directory.

    The dependencies here are ``async`` and read the settings through
    :func:`app_settings` (which honours ``dependency_overrides[get_settings]``):
    a sync dependency costs a thread-pool round trip on every request.
    """
    return (await _services_async(request))[0]


async def get_runner(request: Request) -> JobRunner:
    """The job runner of the configured data directory."""
    return (await _services_async(request))[1]


def _unauthorized(detail: str) -> HTTPException:
    return HTTPException(status.HTTP_401_UNAUTHORIZED, detail=detail,
                         headers={"WWW-Authenticate": "Bearer"})


def bearer_token(authorization: str | None) -> str | None:
    """The key of an ``Authorization: Bearer <key>`` header (None without a header; 401
    for any other form)."""
    if authorization is None:
        return None
    scheme, _, token = authorization.strip().partition(" ")
    if scheme.lower() != "bearer" or not token.strip():
        raise _unauthorized("malformed Authorization header; send `Authorization: Bearer <key>`")
    return token.strip()


def check_principal(store: TrialStore, settings: Settings, authorization: str | None,
                    needed: str) -> Principal:
    """Who is calling, from the Authorization header; 401/403 when ``needed`` is not met.

    Used by the route dependencies and, before any body is read, by the
    request guards (``_guards``). A key that is given must be valid in every
    mode, the open mode included.
    """
    token = bearer_token(authorization)
    if token is None:
        if settings.open_mode and needed == "write":
            return Principal(key_id=None, scope="open")
        if needed == "read" and not settings.require_key_for_reads:
            return Principal(key_id=None, scope="anonymous")
        if count_keys(store) == 0:
            raise _unauthorized("writes are refused: no API key is configured; create one with "
                                "`impactlab keys create --scope write` or start with --open")
        raise _unauthorized("missing API key (Authorization: Bearer <key>)")
    principal = authenticate(store, token)
    if principal is None:
        raise _unauthorized("invalid API key")
    if settings.open_mode and needed == "write":
        return Principal(key_id=principal.key_id, scope="open")
    if needed == "write" and principal.scope != "write":
        raise HTTPException(status.HTTP_403_FORBIDDEN, detail="this API key has scope 'read'; "
                            "writing needs scope 'write'")
    return principal


def _requirement(needed: str, doc: str):
    async def dependency(
        request: Request,
        store: Annotated[TrialStore, Depends(get_store)],
        credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
    ) -> Principal:
        # ``bearer`` documents the scheme in OpenAPI; the header itself is read here
        checked = request.scope.get(PRINCIPAL_KEY)
        if checked is not None and checked[0] == needed:
            return checked[1]  # the request guards checked this key before the body
        settings = app_settings(request.app)
        authorization = request.headers.get("authorization")
        if authorization is None and needed == "read" and not settings.require_key_for_reads:
            return ANONYMOUS  # no I/O: answered on the event loop
        return await run_in_threadpool(check_principal, store, settings, authorization, needed)

    dependency.__name__ = dependency.__qualname__ = f"require_{needed}"
    dependency.__doc__ = doc
    return dependency


require_read = _requirement("read", "Reads: open unless require_key_for_reads; a key given "
                                    "must be valid.")
require_write = _requirement("write", "Writes: a key with scope write (or the server's open "
                                      "mode).")


async def current_settings(request: Request) -> Settings:
    """The settings (``get_settings`` or its override), without a thread-pool round trip."""
    return app_settings(request.app)


Config = Annotated[Settings, Depends(current_settings)]
Store = Annotated[TrialStore, Depends(get_store)]
Runner = Annotated[JobRunner, Depends(get_runner)]
Reader = Annotated[Principal, Depends(require_read)]
Writer = Annotated[Principal, Depends(require_write)]
