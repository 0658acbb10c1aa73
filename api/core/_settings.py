"""Service settings: one pydantic model, read from the environment on demand.

Nothing is read at import time; :func:`get_settings` builds the settings once
(cached) and is injected with ``Depends`` so tests override it with
``app.dependency_overrides[get_settings] = lambda: Settings(...)``.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

ENV_PREFIX = "IMPACTLAB_"


class Settings(BaseModel):
    """Settings of the HTTP service and its trial store."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    data_dir: Path = Field(
        default=Path("impactlab-data"),
        description="Directory holding index.sqlite and trials/ (IMPACTLAB_DATA_DIR).",
    )
    max_upload_bytes: int = Field(
        default=2 * 1024**3,
        gt=0,
        description="Largest accepted recording upload [bytes] (IMPACTLAB_MAX_UPLOAD_BYTES).",
    )
    open_mode: bool = Field(
        default=False,
        description="Accept writes without an API key (IMPACTLAB_OPEN_MODE); logged loudly.",
    )
    require_key_for_reads: bool = Field(
        default=False,
        description="Require a key with scope 'read' for reads too (IMPACTLAB_REQUIRE_KEY_FOR_READS).",
    )
    job_workers: int = Field(
        default=1, ge=1, le=64, description="Worker processes for jobs (IMPACTLAB_JOB_WORKERS)."
    )
    job_executor: Literal["process", "thread", "dask"] = Field(
        default="process",
        description=("Run jobs in worker processes (default), threads (tests) or as tasks on "
                     "the Dask cluster at `job_scheduler` (IMPACTLAB_JOB_EXECUTOR)."),
    )
    job_scheduler: str | None = Field(
        default=None, min_length=1, max_length=256,
        description=("Address of a running Dask distributed scheduler (tcp://host:8786) for "
                     "job_executor 'dask' (IMPACTLAB_JOB_SCHEDULER); its workers must see "
                     "data_dir at the same path. Needs the dask extra."),
    )
    require_camera: bool = Field(
        default=False,
        description="Refuse the synthetic fallback of camera source 'auto' on acquisitions "
                    "(IMPACTLAB_REQUIRE_CAMERA): a run that must be a measurement fails instead.",
    )
    catalogue: Path | None = Field(
        default=None,
        description="A lab's materials catalogue (TOML or JSON) used beside the paper's "
                    "(IMPACTLAB_CATALOGUE, as for the command line).",
    )
    max_acquisition_frames: int = Field(
        default=20000, gt=0, description="Largest acquisition run [frames]."
    )
    max_decoded_bytes: int = Field(
        default=4 * 1024**3,
        gt=0,
        description=("Memory budget of one upload decode or acquisition run: declared frames x "
                     "rows x cols x item size [bytes] (IMPACTLAB_MAX_DECODED_BYTES)."),
    )
    max_json_bytes: int = Field(
        default=1024**2,
        gt=0,
        description="Largest accepted JSON request body [bytes] (IMPACTLAB_MAX_JSON_BYTES).",
    )
    trusted_hosts: tuple[str, ...] = Field(
        default=("localhost", "127.0.0.1", "::1", "testserver"),
        description=("Host header values served (DNS-rebinding guard; `*` allows any). "
                     "IMPACTLAB_TRUSTED_HOSTS, comma-separated; `serve --host` adds its own."),
    )
    body_timeout_s: float = Field(
        default=60.0,
        gt=0,
        description="Longest wait for the next chunk of a request body [s].",
    )
    max_queued_jobs: int = Field(
        default=64, ge=1, description="Jobs queued at once before submissions get 429.")
    max_queued_jobs_per_key: int = Field(
        default=16, ge=1, description="Jobs queued at once per API key (or anonymous caller).")
    job_timeout_s: float = Field(
        default=3600.0, gt=0, description="Longest run of one job before it is failed [s].")
    job_nice: int = Field(
        default=10, ge=0, le=19, description=(
            "CPU priority of the job worker processes below the server's (POSIX nice): "
            "requests first, jobs on the CPU that is left."))
    compute_timeout_s: float = Field(
        default=10.0, gt=0, le=3600.0, description=(
            "Longest computation of one request (a prediction's ODE) before it answers 422, and "
            "longest wait for a free prediction thread before it answers 429 [s]."))

    @model_validator(mode="after")
    def _scheduler_for_dask(self) -> "Settings":
        if self.job_executor == "dask" and self.job_scheduler is None:
            raise ValueError("job_executor 'dask' needs job_scheduler (the scheduler's address, "
                             "tcp://host:8786)")
        return self

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None) -> "Settings":
        """Build settings from ``IMPACTLAB_*`` environment variables."""
        env = os.environ if environ is None else environ
        values: dict[str, object] = {}
        for name in cls.model_fields:
            key = ENV_PREFIX + name.upper()
            if key in env:
                values[name] = env[key]
                if name == "trusted_hosts":
                    values[name] = tuple(h.strip() for h in env[key].split(",") if h.strip())
        return cls.model_validate(values)


_configured: list[Settings] = []  # set by configure_settings (impactlab serve)


def configure_settings(settings: Settings) -> None:
    """Make :func:`get_settings` return ``settings`` in this process (``impactlab serve``).

    The server then needs no ``dependency_overrides``; FastAPI rebuilds every
    dependency of every request while any override is set.
    """
    if not isinstance(settings, Settings):
        raise TypeError(f"`settings` must be Settings, got {type(settings).__name__}")
    _configured[:] = [settings]
    get_settings.cache_clear()


@lru_cache
def get_settings() -> Settings:
    """Return the process-wide settings: those configured, else the environment's (once)."""
    return _configured[0] if _configured else Settings.from_env()
