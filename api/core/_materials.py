"""Projectile and medium references (catalogue slug or properties) as stored dicts.

Thin front of :mod:`api.core._trial_meta`: the records there are the one
implementation; these functions take what the HTTP schemas and the store
hand over (a slug, a spec model, a stored dict).
"""

from __future__ import annotations

import fitting

from ._catalogue import Catalogue
from ._trial_meta import MediumMeta, ProjectileMeta, TrialMeta


def describe_projectile(slug: str) -> dict:
    """A catalogue projectile as the stored/listed dict."""
    return ProjectileMeta.catalogue(slug).to_dict()


def describe_medium(slug: str) -> dict:
    """A catalogue medium as the stored/listed dict."""
    return MediumMeta.catalogue(slug).to_dict()


def projectile_record(ref, catalogue: Catalogue | None = None) -> ProjectileMeta:
    """A slug (the paper's or ``catalogue``'s) or a spec (shape, diameter_cm, ...) as a record."""
    if isinstance(ref, str):
        return (catalogue or Catalogue()).projectile(ref)
    return ProjectileMeta.custom(shape=ref.shape, diameter_cm=ref.diameter_cm,
                                 length_cm=ref.length_cm, density_g_cm3=ref.density_g_cm3,
                                 mass_g=ref.mass_g, name=ref.name)


def medium_record(ref, catalogue: Catalogue | None = None) -> MediumMeta:
    """A slug (the paper's or ``catalogue``'s) or a spec (density_g_cm3, mu, ...) as a record."""
    if isinstance(ref, str):
        return (catalogue or Catalogue()).medium(ref)
    return MediumMeta.custom(density_g_cm3=ref.density_g_cm3, mu=ref.mu,
                             repose_angle_deg=ref.repose_angle_deg,
                             grain_size_mm=ref.grain_size_mm, name=ref.name)


def resolve_projectile(ref) -> dict:
    """A slug or ProjectileSpec as the dict stored in trial metadata."""
    return projectile_record(ref).to_dict()


def resolve_medium(ref) -> dict:
    """A slug or MediumSpec as the dict stored in trial metadata."""
    return medium_record(ref).to_dict()


def fitting_projectile(resolved: dict) -> fitting.Projectile:
    """The ``fitting.Projectile`` of a stored projectile dict."""
    return ProjectileMeta.from_dict(resolved).to_fitting()


def fitting_medium(resolved: dict) -> fitting.Medium:
    """The ``fitting.Medium`` of a stored medium dict (needs mu or the repose angle)."""
    return MediumMeta.from_dict(resolved).to_fitting()


def sample_meta(meta: dict) -> dict:
    """The recording ``meta['sample']`` dict of a trial's stored metadata."""
    return TrialMeta.from_dict(meta).sample()
