"""A lab's own materials catalogue: projectiles and media with measured properties.

The paper's Tables I-II (``fitting.PROJECTILES``, ``fitting.MEDIA``) are always
known; a lab adds its own in a JSON or TOML file (the ``IMPACTLAB_CATALOGUE``
setting or ``impactlab ... --catalogue FILE``)::

    [projectiles.glass_marble_1cm]
    name = "Glass marble 1 cm"
    shape = "sphere"            # or "cylinder" (with length_cm)
    diameter_cm = 1.0
    mass_g = 1.31               # or density_g_cm3

    [media.lab_sand]
    name = "Lab sand"
    density_g_cm3 = 1.62
    repose_angle_deg = 33.0     # or mu
    grain_size_mm = [0.2, 0.4]

The JSON form is the same nesting (``{"projectiles": {...}, "media": {...}}``).
Records are built with :class:`ProjectileMeta.custom` / :class:`MediumMeta.custom`
(the one typed metadata record), with the slug set. A lab slug may not
shadow one of the paper's.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import fitting

from ._trial_meta import MediumMeta, ProjectileMeta

_PROJECTILE_KEYS = {"name", "shape", "diameter_cm", "length_cm", "density_g_cm3", "mass_g"}
_MEDIUM_KEYS = {"name", "density_g_cm3", "mu", "repose_angle_deg", "grain_size_mm"}


@dataclass(frozen=True)
class Catalogue:
    """The paper's materials plus a lab's (``projectiles``/``media``: slug -> record)."""

    projectiles: Mapping[str, ProjectileMeta] = field(default_factory=dict)
    media: Mapping[str, MediumMeta] = field(default_factory=dict)
    path: str | None = None

    def projectile(self, slug: str) -> ProjectileMeta:
        """The paper's projectile ``slug`` or the lab's (ValueError naming both lists)."""
        if slug in fitting.PROJECTILES:
            return ProjectileMeta.catalogue(slug)
        if slug in self.projectiles:
            return self.projectiles[slug]
        raise ValueError(f"unknown projectile {slug!r}; the paper's: "
                         f"{', '.join(sorted(fitting.PROJECTILES))}; the lab's: "
                         f"{', '.join(sorted(self.projectiles)) or 'none'}")

    def medium(self, slug: str) -> MediumMeta:
        """The paper's medium ``slug`` or the lab's."""
        if slug in fitting.MEDIA:
            return MediumMeta.catalogue(slug)
        if slug in self.media:
            return self.media[slug]
        raise ValueError(f"unknown medium {slug!r}; the paper's: "
                         f"{', '.join(sorted(fitting.MEDIA))}; the lab's: "
                         f"{', '.join(sorted(self.media)) or 'none'}")

    def projectile_slugs(self) -> list[str]:
        return sorted(set(fitting.PROJECTILES) | set(self.projectiles))

    def medium_slugs(self) -> list[str]:
        return sorted(set(fitting.MEDIA) | set(self.media))


def _section(data: Mapping, name: str, where: str) -> dict:
    section = data.get(name, {})
    if not isinstance(section, Mapping):
        raise ValueError(f"{where}: `{name}` must be a table of slug = properties")
    return dict(section)


def _entry(properties, allowed: set[str], where: str) -> dict:
    if not isinstance(properties, Mapping):
        raise ValueError(f"{where} must be a table of properties")
    unknown = sorted(set(properties) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: "
                         f"{', '.join(sorted(allowed))}")
    return dict(properties)


def parse_catalogue(data: Mapping, *, where: str = "catalogue") -> Catalogue:
    """A :class:`Catalogue` from its parsed JSON/TOML (ValueError naming the entry and rule)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{where} must be a table with `projectiles` and/or `media`")
    unknown = sorted(set(data) - {"projectiles", "media"})
    if unknown:
        raise ValueError(f"{where}: unknown section(s) {', '.join(unknown)}; allowed: "
                         "projectiles, media")
    projectiles, media = {}, {}
    for slug, properties in _section(data, "projectiles", where).items():
        at = f"{where}: projectiles.{slug}"
        if slug in fitting.PROJECTILES:
            raise ValueError(f"{at} shadows the paper's projectile of that slug; rename it")
        entry = _entry(properties, _PROJECTILE_KEYS, at)
        if "shape" not in entry or "diameter_cm" not in entry:
            raise ValueError(f"{at} needs `shape` and `diameter_cm`")
        try:
            record = ProjectileMeta.custom(**{"name": slug, **entry})
        except (TypeError, ValueError) as error:
            raise ValueError(f"{at}: {error}") from None
        projectiles[str(slug)] = replace(record, slug=str(slug))
    for slug, properties in _section(data, "media", where).items():
        at = f"{where}: media.{slug}"
        if slug in fitting.MEDIA:
            raise ValueError(f"{at} shadows the paper's medium of that slug; rename it")
        entry = _entry(properties, _MEDIUM_KEYS, at)
        if "density_g_cm3" not in entry or ("mu" not in entry
                                            and "repose_angle_deg" not in entry):
            raise ValueError(f"{at} needs `density_g_cm3` and `mu` or `repose_angle_deg`")
        try:
            record = MediumMeta.custom(**{"name": slug, **entry})
        except (TypeError, ValueError) as error:
            raise ValueError(f"{at}: {error}") from None
        if not (record.density_g_cm3 > 0 and record.mu is not None and record.mu > 0):
            raise ValueError(f"{at}: `density_g_cm3` and `mu` must be > 0")
        media[str(slug)] = replace(record, slug=str(slug))
    return Catalogue(projectiles, media, None)


def load_catalogue(path: str | Path | None) -> Catalogue:
    """The lab catalogue in ``path`` (``.toml`` or ``.json``); the paper's alone for None."""
    if path is None or str(path) == "":
        return Catalogue()
    path = Path(path)
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        raise ValueError(f"catalogue file {str(path)!r} does not exist") from None
    try:
        data = tomllib.loads(text.decode("utf-8")) if path.suffix.lower() == ".toml" \
            else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"catalogue file {str(path)!r} is not valid "
                         f"{'TOML' if path.suffix.lower() == '.toml' else 'JSON'}: {error}") from None
    return replace(parse_catalogue(data, where=path.name), path=str(path))


def catalogue_for(path: str | Path | None) -> Catalogue:
    """:func:`load_catalogue`, read again only when the file changes (size or mtime)."""
    if path is None:
        return _NO_LAB_CATALOGUE
    path = Path(path)
    try:
        stat = path.stat()
        stamp = (stat.st_mtime_ns, stat.st_size)
    except OSError:
        stamp = None
    return _cached_catalogue(str(path), stamp)


_NO_LAB_CATALOGUE = Catalogue()


@lru_cache(maxsize=8)
def _cached_catalogue(path: str, stamp) -> Catalogue:
    return load_catalogue(path)
