"""The trial-metadata record: projectile, medium, drop, camera calibration, g, notes.

One typed record, built in one place from the catalogue (``fitting.PROJECTILES``,
``fitting.MEDIA``) or from a lab's own measured properties, with the
projectile's mass and effective diameter taken from ``fitting.Projectile``
(never re-derived here). The store keeps :meth:`TrialMeta.to_dict` as JSON;
:meth:`TrialMeta.from_dict` reads it back (tolerating rows written before a
field existed). Units are CGS and carried in the field names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import fitting

from ._jsonsafe import json_safe

CALIBRATION_KEYS = ("cm_per_px", "stripe_pitch_cm")
"""The recording meta keys a trial's camera calibration may fill in."""


def _number(value) -> float | None:
    """``value`` as a float, or None (None and "" stay None)."""
    if value is None or value == "":
        return None
    return float(value)


def _grain_range(value) -> tuple[float, float]:
    if value is None:
        return (math.nan, math.nan)
    if isinstance(value, (list, tuple)):
        return (float(value[0]), float(value[-1]))
    return (float(value), float(value))


@dataclass(frozen=True)
class ProjectileMeta:
    """A projectile: a catalogue entry (``slug``) or measured properties.

    ``mass_g`` includes the rod; for a catalogue entry it is Table I's
    effective density times the volume (``fitting.Projectile.mass_g``).
    """

    shape: str
    diameter_cm: float
    density_g_cm3: float
    mass_g: float
    length_cm: float | None = None
    slug: str | None = None
    name: str | None = None

    @classmethod
    def catalogue(cls, slug: str) -> ProjectileMeta:
        """The paper's projectile ``slug`` (a key of ``fitting.PROJECTILES``)."""
        if slug not in fitting.PROJECTILES:
            known = ", ".join(sorted(fitting.PROJECTILES))
            raise ValueError(f"unknown projectile {slug!r}; known: {known}")
        item = fitting.PROJECTILES[slug]
        return cls(shape=item.shape, diameter_cm=item.diameter_cm,
                   density_g_cm3=item.density_g_cm3, mass_g=item.mass_g,
                   length_cm=item.length_cm, slug=slug, name=item.name)

    @classmethod
    def custom(cls, *, shape: str, diameter_cm: float, length_cm: float | None = None,
               density_g_cm3: float | None = None, mass_g: float | None = None,
               name: str | None = None) -> ProjectileMeta:
        """A projectile from its measured size and its density or mass (one of the two).

        The volume comes from ``fitting.Projectile`` (sphere or cylinder), so
        the density or the mass follows from the other.
        """
        if density_g_cm3 is None and mass_g is None:
            raise ValueError("a projectile needs `density_g_cm3` or `mass_g`")
        probe = fitting.Projectile(name=name or "custom", shape=shape, density_g_cm3=1.0,
                                   diameter_cm=float(diameter_cm),
                                   length_cm=None if length_cm is None else float(length_cm))
        volume = probe.volume_cm3
        if not (math.isfinite(volume) and volume > 0):
            raise ValueError(f"`diameter_cm` {diameter_cm!r} gives no usable volume ({volume!r})")
        density = float(density_g_cm3) if density_g_cm3 is not None else float(mass_g) / volume
        mass = float(mass_g) if mass_g is not None else density * volume
        return cls(shape=shape, diameter_cm=float(diameter_cm), density_g_cm3=density,
                   mass_g=mass, length_cm=probe.length_cm, slug=None, name=name)

    @classmethod
    def from_dict(cls, data: Mapping) -> ProjectileMeta:
        """The record of a stored projectile dict (catalogue values fill what is missing)."""
        data = dict(data or {})
        slug = data.get("slug") or None
        if slug in fitting.PROJECTILES:
            base = cls.catalogue(slug)
            changes = {key: data[key] for key in ("shape", "diameter_cm", "length_cm",
                                                 "density_g_cm3", "mass_g", "name")
                       if data.get(key) is not None}
            return replace(base, **changes)
        if data.get("shape") is None or data.get("diameter_cm") is None:
            raise ValueError("the projectile needs `shape` and `diameter_cm` (or a catalogue slug)")
        made = cls.custom(shape=data["shape"], diameter_cm=float(data["diameter_cm"]),
                          length_cm=_number(data.get("length_cm")),
                          density_g_cm3=_number(data.get("density_g_cm3")),
                          mass_g=_number(data.get("mass_g")), name=data.get("name"))
        return replace(made, slug=slug)

    def to_fitting(self) -> fitting.Projectile:
        """The ``fitting.Projectile``: the catalogue entry when the sizes are its own."""
        entry = fitting.PROJECTILES.get(self.slug) if self.slug else None
        if (entry is not None and entry.diameter_cm == self.diameter_cm
                and entry.density_g_cm3 == self.density_g_cm3):
            return entry
        return fitting.Projectile(name=self.name or "custom", shape=self.shape,
                                  density_g_cm3=self.density_g_cm3,
                                  diameter_cm=self.diameter_cm, length_cm=self.length_cm)

    @property
    def effective_diameter_cm(self) -> float:
        """Dp' = Dp (sphere) or (3 pi/8) Dp (cylinder) [cm], from ``fitting.Projectile``."""
        return float(self.to_fitting().effective_diameter_cm)

    def to_dict(self) -> dict:
        """The JSON layout a trial stores (and ``GET /materials`` lists)."""
        return json_safe({
            "slug": self.slug, "name": self.name if self.name is not None else self.slug,
            "shape": self.shape, "diameter_cm": self.diameter_cm, "length_cm": self.length_cm,
            "density_g_cm3": self.density_g_cm3, "mass_g": self.mass_g,
            "effective_diameter_cm": self.effective_diameter_cm,
        })


@dataclass(frozen=True)
class MediumMeta:
    """A granular medium: a catalogue entry (``slug``) or measured properties."""

    density_g_cm3: float
    mu: float | None = None
    repose_angle_deg: float | None = None
    grain_size_mm: object = None
    slug: str | None = None
    name: str | None = None

    @classmethod
    def catalogue(cls, slug: str) -> MediumMeta:
        """The paper's medium ``slug`` (a key of ``fitting.MEDIA``)."""
        if slug not in fitting.MEDIA:
            raise ValueError(f"unknown medium {slug!r}; known: {', '.join(sorted(fitting.MEDIA))}")
        item = fitting.MEDIA[slug]
        return cls(density_g_cm3=item.density_g_cm3, mu=item.mu,
                   repose_angle_deg=item.repose_angle_deg,
                   grain_size_mm=list(item.grain_size_mm), slug=slug, name=item.name)

    @classmethod
    def custom(cls, *, density_g_cm3: float, mu: float | None = None,
               repose_angle_deg: float | None = None, grain_size_mm=None,
               name: str | None = None) -> MediumMeta:
        """A medium from measured properties; mu = tan(repose angle) fills the other."""
        if mu is None and repose_angle_deg is not None:
            mu = math.tan(math.radians(float(repose_angle_deg)))
        if repose_angle_deg is None and mu is not None:
            repose_angle_deg = math.degrees(math.atan(float(mu)))
        return cls(density_g_cm3=float(density_g_cm3), mu=_number(mu),
                   repose_angle_deg=_number(repose_angle_deg), grain_size_mm=grain_size_mm,
                   name=name)

    @classmethod
    def from_dict(cls, data: Mapping) -> MediumMeta:
        """The record of a stored medium dict (catalogue values fill what is missing)."""
        data = dict(data or {})
        slug = data.get("slug") or None
        if slug in fitting.MEDIA:
            base = cls.catalogue(slug)
            changes = {key: data[key] for key in ("density_g_cm3", "mu", "repose_angle_deg",
                                                 "grain_size_mm", "name")
                       if data.get(key) is not None}
            return replace(base, **changes)
        if data.get("density_g_cm3") is None:
            raise ValueError("the medium needs `density_g_cm3` (or a catalogue slug)")
        made = cls.custom(density_g_cm3=float(data["density_g_cm3"]), mu=_number(data.get("mu")),
                          repose_angle_deg=_number(data.get("repose_angle_deg")),
                          grain_size_mm=data.get("grain_size_mm"), name=data.get("name"))
        return replace(made, slug=slug)

    def to_fitting(self) -> fitting.Medium:
        """The ``fitting.Medium`` (needs mu or the repose angle)."""
        entry = fitting.MEDIA.get(self.slug) if self.slug else None
        if entry is not None and entry.density_g_cm3 == self.density_g_cm3 and (
                self.mu is None or math.isclose(entry.mu, self.mu, rel_tol=1e-12)):
            return entry
        if self.repose_angle_deg is None:
            raise ValueError("`medium` needs `mu` or `repose_angle_deg` for a prediction")
        return fitting.Medium(name=self.name or "custom", density_g_cm3=self.density_g_cm3,
                              repose_angle_deg=self.repose_angle_deg,
                              grain_size_mm=_grain_range(self.grain_size_mm))

    def to_dict(self) -> dict:
        """The JSON layout a trial stores (and ``GET /materials`` lists)."""
        return json_safe({
            "slug": self.slug, "name": self.name if self.name is not None else self.slug,
            "density_g_cm3": self.density_g_cm3, "mu": self.mu,
            "repose_angle_deg": self.repose_angle_deg, "grain_size_mm": self.grain_size_mm,
        })


@dataclass(frozen=True)
class CameraCalibration:
    """How pixels and frames become cm and s, and what recorded them."""

    cm_per_px: float | None = None
    stripe_pitch_cm: float | None = None
    frame_rate_hz: float | None = None
    exposure_s: float | None = None
    bit_depth: int | None = None
    source: str | None = None

    @classmethod
    def from_dict(cls, data: Mapping | None) -> CameraCalibration:
        data = dict(data or {})
        bit_depth = data.get("bit_depth")
        return cls(cm_per_px=_number(data.get("cm_per_px")),
                   stripe_pitch_cm=_number(data.get("stripe_pitch_cm")),
                   frame_rate_hz=_number(data.get("frame_rate_hz")),
                   exposure_s=_number(data.get("exposure_s")),
                   bit_depth=None if bit_depth is None else int(bit_depth),
                   source=data.get("source"))

    def to_dict(self) -> dict:
        """The stored ``camera`` dict (null where a value is not known)."""
        return json_safe(dict(self.__dict__))

    def fill(self, recording_meta: Mapping) -> dict:
        """A recording's meta with the calibration it lacks taken from this trial's camera.

        The recording's own ``cm_per_px`` / ``stripe_pitch_cm`` win (the
        camera wrote them); the trial's fill in what is missing.
        """
        out = dict(recording_meta)
        for key in CALIBRATION_KEYS:
            if out.get(key) is None and getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


@dataclass(frozen=True)
class TrialMeta:
    """Everything a trial needs for processing, fits and predictions.

    ``projectile`` / ``medium`` may be None for footage whose sample is not
    known yet; ``extra`` keeps further top-level keys (e.g. the demo's
    ``campaign`` tag) round-tripped unchanged.
    """

    projectile: ProjectileMeta | None
    medium: MediumMeta | None
    free_fall_cm: float | None = None
    total_drop_cm: float | None = None
    camera: CameraCalibration = field(default_factory=CameraCalibration)
    g_cm_s2: float = fitting.G_CM_S2
    notes: str = ""
    source: str | None = None
    truth: dict | None = None
    extra: dict = field(default_factory=dict)

    _KNOWN = ("projectile", "medium", "free_fall_cm", "total_drop_cm", "camera", "g_cm_s2",
              "notes", "source", "truth")

    @classmethod
    def from_dict(cls, data: Mapping) -> TrialMeta:
        """The record of a stored metadata dict."""
        data = dict(data or {})
        projectile = data.get("projectile")
        medium = data.get("medium")
        g = _number(data.get("g_cm_s2"))
        return cls(
            projectile=ProjectileMeta.from_dict(projectile) if _described(projectile) else None,
            medium=MediumMeta.from_dict(medium) if _described(medium) else None,
            free_fall_cm=_number(data.get("free_fall_cm")),
            total_drop_cm=_number(data.get("total_drop_cm")),
            camera=CameraCalibration.from_dict(data.get("camera")),
            g_cm_s2=fitting.G_CM_S2 if g is None else g,
            notes=str(data.get("notes") or ""),
            source=data.get("source"),
            truth=data.get("truth") if isinstance(data.get("truth"), dict) else None,
            extra={key: value for key, value in data.items() if key not in cls._KNOWN},
        )

    @classmethod
    def from_recording(cls, recording, **extra) -> TrialMeta:
        """The metadata of a recording's ``meta`` (its ``sample``, calibration, truth).

        The recording's own sample values win over the catalogue's (they made
        the frames); the scalar part of a synthetic recording's ``truth`` is
        kept (arrays stay in the recording).
        """
        meta = dict(recording.meta)
        sample = dict(meta.get("sample") or {})
        projectile = {key: sample.get(key) for key in (
            "shape", "diameter_cm", "length_cm", "density_g_cm3", "mass_g")}
        projectile["slug"] = sample.get("projectile")
        medium = {"slug": sample.get("medium"), "density_g_cm3": sample.get("medium_density_g_cm3"),
                  "mu": sample.get("mu")}
        truth = meta.get("truth")
        scalar_truth = None
        if isinstance(truth, dict):
            scalar_truth = {key: value for key, value in truth.items()
                            if isinstance(value, (int, float, str, bool)) or value is None}
        known = {key: extra.pop(key) for key in list(extra) if key in cls._KNOWN}
        record = cls(
            projectile=_tolerant(ProjectileMeta.from_dict, projectile),
            medium=_tolerant(MediumMeta.from_dict, medium),
            free_fall_cm=_number(sample.get("free_fall_cm")),
            camera=CameraCalibration.from_dict({key: meta.get(key) for key in (
                "source", "frame_rate_hz", "exposure_s", "bit_depth", "cm_per_px",
                "stripe_pitch_cm")}),
            source=meta.get("source"),
            truth=scalar_truth,
            extra=extra,
        )
        return replace(record, **known)

    @property
    def mass_g(self) -> float:
        """The projectile's mass [g] (ValueError when the projectile is not known)."""
        if self.projectile is None:
            raise ValueError("the trial has no projectile; set `projectile` (slug or properties)")
        return self.projectile.mass_g

    def to_dict(self) -> dict:
        """The JSON the store keeps (the layout of ``GET /trials/{id}``'s ``meta``)."""
        out = {
            "projectile": None if self.projectile is None else self.projectile.to_dict(),
            "medium": None if self.medium is None else self.medium.to_dict(),
            "free_fall_cm": self.free_fall_cm,
            "total_drop_cm": self.total_drop_cm,
            "camera": self.camera.to_dict(),
            "g_cm_s2": self.g_cm_s2,
            "notes": self.notes,
        }
        if self.source is not None:
            out["source"] = self.source
        if self.truth is not None:
            out["truth"] = self.truth
        out.update(self.extra)
        return json_safe(out)

    def sample(self) -> dict:
        """The ``meta['sample']`` dict a recording of this trial carries."""
        projectile = self.projectile.to_dict() if self.projectile is not None else {}
        medium = self.medium.to_dict() if self.medium is not None else {}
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
            "free_fall_cm": self.free_fall_cm,
        })


def _described(part) -> bool:
    """Whether a stored projectile/medium dict says anything (a slug or a property)."""
    return isinstance(part, Mapping) and any(value is not None for value in part.values())


def _tolerant(build, part):
    """``build(part)``, or None when a recording's sample does not describe it fully."""
    if not _described(part):
        return None
    try:
        return build(part)
    except (TypeError, ValueError):
        return None
