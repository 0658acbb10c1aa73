"""Health and the materials catalogue."""

from __future__ import annotations

import errno
import functools
import os
import shutil
import time
import uuid
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field

import fitting
from api.core import catalogue_for, describe_medium, describe_projectile, software_version, utc_now
from api.http._deps import Config, Reader, Store
from api.http._responses import READ

router = APIRouter(prefix="/api/v1", tags=["system"])


class HealthPublic(BaseModel):
    status: str = Field(description="'ok' when the data directory takes a real write and has "
                                    "free space above the threshold, else 'degraded'.")
    version: str
    time: str = Field(description="Server UTC time, ISO 8601.")
    data_dir_writable: bool = Field(
        description="A probe file was written, flushed, fsynced and removed in the data "
                    "directory (checked at most every HEALTH_PROBE_TTL_S seconds).")
    free_bytes: int | None = Field(
        default=None, description="Free space of the data directory's file system [bytes] "
                                  "(None if it cannot be measured).")
    min_free_bytes: int = Field(description="Free space below which the service is degraded "
                                            "[bytes].")
    reasons: list[str] = Field(default_factory=list,
                               description="Why the status is 'degraded' (empty when 'ok').")


#: free space below which /health says "degraded" [bytes]
HEALTH_MIN_FREE_BYTES = 256 * 1024**2
#: how long one write probe's answer is reused [s] (the probe fsyncs a file)
HEALTH_PROBE_TTL_S = 2.0
_PROBE_BYTES = b"impactlab health probe\n" * 171  # ~4 KiB: one file-system block
_probes: dict[str, tuple[float, str | None]] = {}


@functools.cache
def _version() -> str:
    """The software version (read from the package metadata once: it costs ~1 ms)."""
    return software_version()


def _write_probe(data_dir: Path) -> str | None:
    """Write, fsync and remove a small file in ``data_dir``; None if it worked, else why."""
    path = data_dir / f".health-probe-{uuid.uuid4().hex}"
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.write(fd, _PROBE_BYTES)
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as error:
        code = errno.errorcode.get(error.errno or 0, "error")
        return f"the data directory does not take a write ({code}: {error.strerror})"
    finally:
        try:
            os.unlink(path)
        except OSError:
            pass
    return None


def _probe_is_fresh(data_dir: Path) -> bool:
    cached = _probes.get(os.fspath(data_dir))
    return cached is not None and time.monotonic() - cached[0] < HEALTH_PROBE_TTL_S


def _cached_probe(data_dir: Path) -> str | None:
    key = os.fspath(data_dir)
    now = time.monotonic()
    if _probe_is_fresh(data_dir):
        return _probes[key][1]
    problem = _write_probe(data_dir)
    _probes[key] = (now, problem)
    return problem


def health(data_dir: Path, *, min_free_bytes: int = HEALTH_MIN_FREE_BYTES,
           use_cache: bool = True) -> HealthPublic:
    """The truth about the data directory: a real write probe and its free space."""
    reasons = []
    problem = _cached_probe(data_dir) if use_cache else _write_probe(data_dir)
    if problem is not None:
        reasons.append(problem)
    try:
        free = int(shutil.disk_usage(data_dir).free)
    except OSError as error:
        free = None
        reasons.append(f"the data directory's free space cannot be measured ({error.strerror})")
    if free is not None and free < min_free_bytes:
        reasons.append(f"free space {free} bytes ({free / 1024**2:.1f} MiB) is under the "
                       f"threshold of {min_free_bytes} bytes ({min_free_bytes / 1024**2:.0f} MiB)")
    return HealthPublic(status="degraded" if reasons else "ok", version=_version(),
                        time=utc_now(), data_dir_writable=problem is None, free_bytes=free,
                        min_free_bytes=min_free_bytes, reasons=reasons)


class MaterialsPublic(BaseModel):
    projectiles: list[dict[str, Any]] = Field(
        description="slug, name, shape, diameter_cm, length_cm, density_g_cm3, mass_g.")
    media: list[dict[str, Any]] = Field(
        description="slug, name, density_g_cm3, mu, repose_angle_deg, grain_size_mm.")


@router.get("/health", response_model=HealthPublic, responses=READ)
async def read_health(store: Store, principal: Reader) -> HealthPublic:
    """Service status and version; "degraded", with reasons, when the data directory does not
    take a real write or its free space is under the threshold."""
    if _probe_is_fresh(store.data_dir):  # no thread hop while the last probe holds
        return health(store.data_dir)
    return await run_in_threadpool(health, store.data_dir)


@router.get("/materials", response_model=MaterialsPublic, responses=READ)
def read_materials(principal: Reader, settings: Config) -> Response:
    """The catalogue: the paper's projectiles and media (Tables I and II), then the lab's own
    (the server's ``catalogue`` file); ``source`` says which."""
    lab = catalogue_for(settings.catalogue)  # the same object until the file changes
    held, body = _last_materials[0]
    if held is not lab:
        body = _materials_json(lab)
        _last_materials[0] = (lab, body)
    return Response(body, media_type="application/json")


_last_materials: list[tuple] = [(None, b"")]
"""The catalogue last answered and its JSON (a catalogue is immutable; the lab's file,
when it changes, gives a new one)."""


def _materials_json(lab) -> bytes:
    return MaterialsPublic(
        projectiles=[{**describe_projectile(slug), "source": "paper"}
                     for slug in sorted(fitting.PROJECTILES)]
        + [{**lab.projectiles[slug].to_dict(), "slug": slug, "source": "lab"}
           for slug in sorted(lab.projectiles)],
        media=[{**describe_medium(slug), "source": "paper"} for slug in sorted(fitting.MEDIA)]
        + [{**lab.media[slug].to_dict(), "slug": slug, "source": "lab"}
           for slug in sorted(lab.media)],
    ).model_dump_json().encode()
