"""Projectile and medium references (catalogue slug or properties) resolved to dicts.

The resolved dicts are what a trial stores in its metadata, so processing and
fits need no further input (the projectile's ``mass_g`` is always there).
"""

from __future__ import annotations

import math

import fitting

from ._jsonsafe import json_safe


def projectile_mass_g(shape: str, diameter_cm: float, length_cm: float | None,
                      density_g_cm3: float) -> float:
    """Mass of a solid sphere or cylinder [g]."""
    if shape == "sphere":
        return density_g_cm3 * math.pi / 6.0 * diameter_cm**3
    return density_g_cm3 * math.pi / 4.0 * diameter_cm**2 * float(length_cm)


def describe_projectile(slug: str, item) -> dict:
    """A catalogue projectile as a JSON-safe dict."""
    return json_safe({
        "slug": slug,
        "name": getattr(item, "name", slug),
        "shape": item.shape,
        "diameter_cm": item.diameter_cm,
        "length_cm": getattr(item, "length_cm", None),
        "density_g_cm3": item.density_g_cm3,
        "mass_g": item.mass_g,
        "effective_diameter_cm": getattr(item, "effective_diameter_cm", None),
    })


def describe_medium(slug: str, item) -> dict:
    """A catalogue medium as a JSON-safe dict."""
    return json_safe({
        "slug": slug,
        "name": getattr(item, "name", slug),
        "density_g_cm3": item.density_g_cm3,
        "mu": getattr(item, "mu", None),
        "repose_angle_deg": getattr(item, "repose_angle_deg", None),
        "grain_size_mm": getattr(item, "grain_size_mm", None),
    })


def resolve_projectile(ref) -> dict:
    """A slug or ProjectileSpec as the dict stored in trial metadata."""
    if isinstance(ref, str):
        return describe_projectile(ref, fitting.PROJECTILES[ref])
    density = ref.density_g_cm3
    mass_g = ref.mass_g
    volume = projectile_mass_g(ref.shape, ref.diameter_cm, ref.length_cm, 1.0)
    if mass_g is None:
        mass_g = density * volume
    if density is None:
        density = mass_g / volume
    return json_safe({
        "slug": None, "name": ref.name, "shape": ref.shape, "diameter_cm": ref.diameter_cm,
        "length_cm": ref.length_cm, "density_g_cm3": density, "mass_g": mass_g,
    })


def resolve_medium(ref) -> dict:
    """A slug or MediumSpec as the dict stored in trial metadata."""
    if isinstance(ref, str):
        return describe_medium(ref, fitting.MEDIA[ref])
    mu, angle = ref.mu, ref.repose_angle_deg
    if mu is None and angle is not None:
        mu = math.tan(math.radians(angle))
    if angle is None and mu is not None:
        angle = math.degrees(math.atan(mu))
    return json_safe({
        "slug": None, "name": ref.name, "density_g_cm3": ref.density_g_cm3, "mu": mu,
        "repose_angle_deg": angle, "grain_size_mm": ref.grain_size_mm,
    })


def fitting_projectile(resolved: dict):
    """The ``fitting.Projectile`` for a resolved projectile dict."""
    if resolved.get("slug"):
        return fitting.PROJECTILES[resolved["slug"]]
    return fitting.Projectile(
        name=resolved.get("name") or "custom",
        shape=resolved["shape"],
        density_g_cm3=resolved["density_g_cm3"],
        diameter_cm=resolved["diameter_cm"],
        length_cm=resolved.get("length_cm"),
    )


def fitting_medium(resolved: dict):
    """The ``fitting.Medium`` for a resolved medium dict (needs mu or the repose angle)."""
    if resolved.get("slug"):
        return fitting.MEDIA[resolved["slug"]]
    if resolved.get("repose_angle_deg") is None:
        raise ValueError("`medium` needs `mu` or `repose_angle_deg` for a prediction")
    return fitting.Medium(
        name=resolved.get("name") or "custom",
        density_g_cm3=resolved["density_g_cm3"],
        repose_angle_deg=resolved["repose_angle_deg"],
        grain_size_mm=_grain_range(resolved.get("grain_size_mm")),
    )


def _grain_range(value) -> tuple[float, float]:
    if value is None:
        return (float("nan"), float("nan"))
    if isinstance(value, (list, tuple)):
        return (float(value[0]), float(value[-1]))
    return (float(value), float(value))


def sample_meta(meta: dict) -> dict:
    """The recording ``meta['sample']`` dict of a trial's metadata."""
    projectile, medium = meta.get("projectile") or {}, meta.get("medium") or {}
    return json_safe({
        "projectile": projectile.get("slug"),
        "shape": projectile.get("shape"),
        "diameter_cm": projectile.get("diameter_cm"),
        "length_cm": projectile.get("length_cm"),
        "density_g_cm3": projectile.get("density_g_cm3"),
        "mass_g": projectile.get("mass_g"),
        "medium": medium.get("slug"),
        "medium_density_g_cm3": medium.get("density_g_cm3"),
        "mu": medium.get("mu"),
        "free_fall_cm": meta.get("free_fall_cm"),
    })
