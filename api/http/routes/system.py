"""Health and the materials catalogue."""

from __future__ import annotations

import os
from typing import Any

from fastapi import APIRouter
from pydantic import BaseModel, Field

import fitting
from api.core import describe_medium, describe_projectile, software_version, utc_now
from api.http._deps import Reader, Store
from api.http._responses import READ

router = APIRouter(prefix="/api/v1", tags=["system"])


class HealthPublic(BaseModel):
    status: str = Field(description="'ok' when the store is writable.")
    version: str
    time: str = Field(description="Server UTC time, ISO 8601.")
    data_dir_writable: bool


class MaterialsPublic(BaseModel):
    projectiles: list[dict[str, Any]] = Field(
        description="slug, name, shape, diameter_cm, length_cm, density_g_cm3, mass_g.")
    media: list[dict[str, Any]] = Field(
        description="slug, name, density_g_cm3, mu, repose_angle_deg, grain_size_mm.")


@router.get("/health", response_model=HealthPublic, responses=READ)
def read_health(store: Store, principal: Reader) -> HealthPublic:
    """Service status, version and whether the data directory is writable."""
    writable = os.access(store.data_dir, os.W_OK)
    return HealthPublic(status="ok" if writable else "degraded", version=software_version(),
                        time=utc_now(), data_dir_writable=writable)


@router.get("/materials", response_model=MaterialsPublic, responses=READ)
def read_materials(principal: Reader) -> MaterialsPublic:
    """The catalogue of projectiles and granular media (the paper's Tables I and II)."""
    return MaterialsPublic(
        projectiles=[describe_projectile(slug) for slug in sorted(fitting.PROJECTILES)],
        media=[describe_medium(slug) for slug in sorted(fitting.MEDIA)],
    )
