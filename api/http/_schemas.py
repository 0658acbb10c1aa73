"""Request and response bodies of the HTTP service (pydantic), units in names."""

from __future__ import annotations

import re
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

import fitting
from api.core import catalogue_for, get_settings, read_fit_json
from api.store import TRIAL_ID_PATTERN

SLUG_PATTERN = r"^[a-z0-9_]{1,64}$"
MODEL_PATTERN = r"^[a-z0-9_+]{1,64}$"


class StrictModel(BaseModel):
    """Input bodies: unknown fields and NaN/inf are rejected with 422."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ValidationIssue(BaseModel):
    loc: list[str | int] = Field(description="Where the invalid value is (body, query, path ...).")
    msg: str
    type: str


class ErrorBody(BaseModel):
    """Every error answer: a readable detail, or the list of invalid fields (422)."""

    detail: str | list[ValidationIssue]


# -- materials -----------------------------------------------------------------
class ProjectileSpec(StrictModel):
    """A projectile given by its properties instead of a catalogue slug."""

    name: str | None = Field(None, max_length=200, description="Free-form name.")
    shape: Literal["sphere", "cylinder"] = Field(description="Projectile shape.")
    diameter_cm: float = Field(gt=0, le=1000, description="Diameter [cm].")
    length_cm: float | None = Field(None, gt=0, le=1000, description="Cylinder length [cm].")
    density_g_cm3: float | None = Field(None, gt=0, le=100, description="Density [g/cm^3].")
    mass_g: float | None = Field(None, gt=0, le=1e7, description="Mass [g].")

    @model_validator(mode="after")
    def _complete(self) -> ProjectileSpec:
        if self.shape == "cylinder" and self.length_cm is None:
            raise ValueError("`length_cm` is required for a cylinder")
        if self.shape == "sphere" and self.length_cm is not None:
            raise ValueError("`length_cm` must be omitted for a sphere")
        if self.density_g_cm3 is None and self.mass_g is None:
            raise ValueError("give `density_g_cm3` or `mass_g`")
        return self


class MediumSpec(StrictModel):
    """A granular medium given by its properties instead of a catalogue slug."""

    name: str | None = Field(None, max_length=200, description="Free-form name.")
    density_g_cm3: float = Field(gt=0, le=100, description="Bulk (packing) density [g/cm^3].")
    mu: float | None = Field(None, gt=0, le=100, description="Friction coefficient tan(repose angle) [1].")
    repose_angle_deg: float | None = Field(None, gt=0, lt=90, description="Angle of repose [deg].")
    grain_size_mm: float | None = Field(None, gt=0, le=1000, description="Grain size [mm].")


def _check_slug(value: object, what: str) -> object:
    """A slug must be the paper's or the lab catalogue's (the server's ``catalogue`` setting)."""
    if not isinstance(value, str):
        return value
    catalogue = catalogue_for(get_settings().catalogue)
    known = catalogue.projectile_slugs() if what == "projectile" else catalogue.medium_slugs()
    if value not in known:
        raise ValueError(f"unknown {what} {value!r}; known: {', '.join(known) or 'none'}")
    return value


ProjectileRef = str | ProjectileSpec
MediumRef = str | MediumSpec


class CameraMeta(StrictModel):
    """Camera calibration and timing."""

    cm_per_px: float | None = Field(None, gt=0, le=1e3, description="Image scale [cm/px].")
    stripe_pitch_cm: float | None = Field(None, gt=0, le=1e3, description="Rod stripe pitch [cm].")
    frame_rate_hz: float | None = Field(None, gt=0, le=1e8, description="Frame rate [Hz].")
    exposure_s: float | None = Field(None, gt=0, le=10, description="Exposure time [s].")


class MaterialRefs(StrictModel):
    """A projectile and a medium, each a catalogue slug or explicit properties."""

    projectile: ProjectileRef = Field(
        description="Catalogue slug (GET /api/v1/materials) or explicit properties.")
    medium: MediumRef = Field(description="Catalogue slug or explicit properties.")

    @field_validator("projectile")
    @classmethod
    def _known_projectile(cls, value):
        return _check_slug(value, "projectile")

    @field_validator("medium")
    @classmethod
    def _known_medium(cls, value):
        return _check_slug(value, "medium")


class TrialCreate(MaterialRefs):
    """A new trial: projectile, medium, drop height and camera metadata."""

    free_fall_cm: float | None = Field(
        None, ge=0, le=1e5, description="Free-fall height of the tip above the surface [cm].")
    total_drop_cm: float | None = Field(
        None, gt=0, le=1e5, description="Total drop distance H = free fall + depth [cm].")
    camera: CameraMeta = Field(default_factory=CameraMeta)
    g_cm_s2: float = Field(fitting.G_CM_S2, gt=0, le=1e5, description="Gravity [cm/s^2].")
    notes: str = Field("", max_length=10000, description="Free text.")


class TrialUpdate(StrictModel):
    """Corrections to a trial's metadata: only the fields given change (a new metadata version)."""

    projectile: ProjectileRef | None = Field(
        None, description="Catalogue slug (GET /api/v1/materials) or explicit properties.")
    medium: MediumRef | None = Field(None, description="Catalogue slug or explicit properties.")
    free_fall_cm: float | None = Field(
        None, ge=0, le=1e5, description="Free-fall height of the tip above the surface [cm].")
    total_drop_cm: float | None = Field(
        None, gt=0, le=1e5, description="Total drop distance H = free fall + depth [cm].")
    camera: CameraMeta | None = Field(None, description="Calibration fields to change.")
    g_cm_s2: float | None = Field(None, gt=0, le=1e5, description="Gravity [cm/s^2].")
    notes: str | None = Field(None, max_length=10000, description="Free text.")

    @field_validator("projectile")
    @classmethod
    def _known_projectile(cls, value):
        return value if value is None else _check_slug(value, "projectile")

    @field_validator("medium")
    @classmethod
    def _known_medium(cls, value):
        return value if value is None else _check_slug(value, "medium")


class MetaVersionPublic(BaseModel):
    meta_version: int = Field(ge=1)
    replaced: str | None = Field(description="When this version was superseded (null: current).")
    meta: dict[str, Any]


class MetaHistoryPublic(BaseModel):
    data: list[MetaVersionPublic] = Field(description="Every metadata version, oldest first.")


class RecordingSummary(BaseModel):
    n_frames: int
    rows: int
    cols: int
    dtype: str
    source: str | None = None
    frame_rate_hz: float | None = None
    cm_per_px: float | None = None
    stripe_pitch_cm: float | None = None
    dropped_frames: int | None = None
    size_bytes: int = Field(description="Stored file size [bytes].")


class TrialPublic(BaseModel):
    trial_id: str = Field(pattern=TRIAL_ID_PATTERN)
    created: str = Field(description="UTC creation time, ISO 8601.")
    meta: dict[str, Any] = Field(description="Resolved metadata: projectile (with mass_g), medium, "
                                 "free_fall_cm, total_drop_cm, camera, g_cm_s2, notes.")
    recording: RecordingSummary | None
    tracks: list[int] = Field(description="Track versions.")
    fits: list[int] = Field(description="Fit versions.")
    latest_fit: dict[str, Any] | None = Field(description=(
        "Summary of the latest fit: k_g_s2 [g/s^2], d1_cm [cm, null = inf], v0_cm_s [cm/s], "
        "f0_dyn [dyn], model, success, status (ok, warning, failed), track_version, "
        "meta_version and stale (the metadata changed since)."))
    meta_version: int = Field(1, ge=1, description="Version of the metadata (1, 2, ... per edit).")
    synthetic: bool = Field(False, description="The recording comes from the synthetic camera.")
    error: str | None = Field(None, description=(
        "Set only in listings, for a stored trial that cannot be read: what is wrong with it "
        "(its unreadable parts are empty; GET of that trial answers 409 with the same words)."))

    @field_validator("latest_fit")
    @classmethod
    def _fit_vocabulary(cls, value):
        """Summaries indexed before the units-in-names vocabulary (k, d1, ...) read in it."""
        return None if value is None else read_fit_json(value)


class TrialsPublic(BaseModel):
    data: list[TrialPublic]
    count: int = Field(description="Trials matching the filters (all pages).")
    limit: int
    offset: int


# -- jobs ----------------------------------------------------------------------
class JobPublic(BaseModel):
    job_id: str
    kind: Literal["process", "fit", "joint_fit", "acquire"]
    trial_id: str | None
    status: Literal["queued", "running", "succeeded", "failed"]
    progress: float = Field(ge=0, le=1, description="Fraction done.")
    created: str
    started: str | None
    finished: str | None
    result_url: str | None = Field(description="Where the result is, once succeeded.")
    error: str | None


class JobsPublic(BaseModel):
    data: list[JobPublic]


# Bounds of the velocimetry settings a job may override: what drives the cost
# (passes, orders, frame counts) is capped so that no request can buy a run
# many times the presets' (velocimetry checks everything else on its own).
INTEGER_SETTING_BOUNDS = {
    "passes": (1, 6), "gn_steps": (1, 10), "illumination_order": (0, 6),
    "rod_map_passes": (0, 8), "pitch_frames": (1, 16384), "template_frames": (1, 4096),
    "predictor_lag": (1, 256), "sg_window": (3, 501), "sg_order": (1, 6),
    "map_iterations": (0, 8), "map_frames": (8, 10**9), "map_knots_per_px": (1, 8),
    "light_degree": (0, 16),
}
NUMBER_SETTING_BOUNDS = {
    "harmonic_cutoff": (0.0, 10.0), "pitch_px": (0.0, 1e4), "taper_px": (0.0, 1e4),
    "warp_bin_px": (0.0, 1e4), "outlier_sigma": (0.0, 1e3), "outlier_floor_px": (0.0, 1e3),
    "low_snr": (0.0, 1e6), "rod_threshold": (0.0, 1.0), "blank_fraction": (0.0, 1.0),
    "direction_margin": (0.0, 0.5),
}


def _settable() -> set[str]:
    import velocimetry  # the settable fields are the presets' (velocimetry._presets)

    return {name for preset in velocimetry.PRESETS.values() for name in preset}


class ProcessCreate(StrictModel):
    """A processing run: a velocimetry preset plus optional field-by-field overrides."""

    preset: Literal["fast", "balanced", "accurate"] = "balanced"
    roi: list[int] | None = Field(None, min_length=2, max_length=4,
                                  description="Region of interest passed to velocimetry.track [px].")
    overrides: dict[str, float | int | bool | str] = Field(
        default_factory=dict, max_length=64, description=(
            "Extra velocimetry.track settings (the presets' fields). Bounded: "
            + ", ".join(f"{name} {low}-{high}" for name, (low, high) in
                        INTEGER_SETTING_BOUNDS.items()) + "."))

    @field_validator("roi")
    @classmethod
    def _roi(cls, value: list[int] | None) -> list[int] | None:
        if value is not None and any(not 0 <= item <= 100000 for item in value):
            raise ValueError("`roi` entries must be pixel indices from 0 to 100000")
        return value

    @field_validator("overrides")
    @classmethod
    def _bounded(cls, value: dict) -> dict:
        unknown = sorted(set(value) - _settable())
        if unknown:
            raise ValueError(f"unknown setting(s) {unknown}; known: {sorted(_settable())}")
        for name, item in value.items():
            if name in INTEGER_SETTING_BOUNDS:
                low, high = INTEGER_SETTING_BOUNDS[name]
                if isinstance(item, bool) or not isinstance(item, int) or not low <= item <= high:
                    raise ValueError(f"`{name}` must be an integer from {low} to {high}, "
                                     f"got {item!r}")
            elif name in NUMBER_SETTING_BOUNDS:
                low, high = NUMBER_SETTING_BOUNDS[name]
                if isinstance(item, (bool, str)) or not low <= item <= high:
                    raise ValueError(f"`{name}` must be a number from {low} to {high}, "
                                     f"got {item!r}")
        return value

    def as_settings(self) -> dict:
        settings = {"preset": self.preset, **self.overrides}
        if self.roi is not None:
            settings["roi"] = tuple(self.roi)
        return settings


class FitCreate(StrictModel):
    """A fit of one trial's track (latest unless track_version is given)."""

    track_version: int | None = Field(None, ge=1, le=10**9)
    model: str = Field("auto", pattern=MODEL_PATTERN, description="Force-law terms, or 'auto'.")


class JointFitCreate(StrictModel):
    """A joint fit: k and d1 shared, v0 per trial (same projectile)."""

    trial_ids: list[str] = Field(min_length=2, max_length=200)
    model: str = Field("auto", pattern=MODEL_PATTERN)

    @field_validator("trial_ids")
    @classmethod
    def _ids(cls, value: list[str]) -> list[str]:

        for item in value:
            if re.fullmatch(TRIAL_ID_PATTERN, item) is None:
                raise ValueError(f"malformed trial id {item!r}")
        if len(set(value)) != len(value):
            raise ValueError("`trial_ids` must be unique")
        return value


class AcquisitionCreate(StrictModel):
    """An acquisition run into a trial that has no recording yet."""

    source: str = Field(
        "synthetic", max_length=300,
        pattern=r"^(synthetic|auto|opencv:[0-9]{1,2}|pylon|pylon:[0-9A-Za-z-]{1,40})$",
        description="Camera source (synthetic, auto, opencv:<index>, pylon (the first Basler "
                    "camera pypylon finds) or pylon:<serial>; pylon needs the `pylon` extra, "
                    'pip install ".[pylon]").')
    n_frames: int | None = Field(None, ge=2, le=100000, description=(
        "Frames to record (synthetic default: until the projectile rests, plus a margin)."))
    frame_rate_hz: float = Field(20000.0, gt=0, le=1e7, description="Frame rate [Hz].")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="Seed of the synthetic camera.")
    rows: int | None = Field(None, ge=8, le=4096, description="Synthetic image rows [px].")
    cols: int | None = Field(None, ge=4, le=4096, description="Synthetic image columns [px].")


# -- tracks and fits -----------------------------------------------------------
VerdictStatus = Literal["ok", "warning", "failed"]


class VerdictReason(BaseModel):
    """One reason of a verdict (``api.pipeline._verdicts`` lists the codes)."""

    code: str = Field(description="not_converged, poor_fit, unidentifiable, too_few_samples, "
                      "aliasing_risk, frame_rate_implausible, free_fall_not_g, synthetic_source, ...")
    severity: Literal["info", "warning", "failed"]
    message: str


class TrackPublic(BaseModel):
    trial_id: str
    version: int
    created: str
    every: int = Field(description="Decimation: every n-th sample is returned.")
    t_s: list[float | None]
    z_cm: list[float | None]
    v_cm_s: list[float | None]
    a_cm_s2: list[float | None]
    z_err_cm: list[float | None]
    v_err_cm_s: list[float | None]
    a_err_cm_s2: list[float | None]
    valid: list[bool]
    z_origin: Literal["surface", "first_frame"] = Field(description=(
        "Where z = 0 is: the surface once a fit of this track located the contact, else the "
        "first frame."))
    cm_per_px: float | None
    settings: dict[str, Any]
    quality: dict[str, Any]
    provenance: dict[str, Any]
    status: VerdictStatus | None = Field(None, description=(
        "The track's verdict: ok, warning or failed (null for tracks made before verdicts)."))
    reasons: list[VerdictReason] = Field(default_factory=list, description="Why (code, severity, message).")
    meta_version: int = Field(1, description="The trial metadata version the track used.")
    stale: bool = Field(False, description="The trial's metadata changed since this track.")
    nonfinite: dict[str, Any] | None = Field(None, exclude_if=lambda flags: flags is None, description=(
        "Where a null stands for a non-finite number: member -> 'inf', '-inf' or 'nan', or for "
        "a series {sample index: 'nan', ...} (docs/architecture.md, 'JSON: null and its flag'); "
        "absent when every number is finite."))


class VersionSummary(BaseModel):
    model_config = ConfigDict(extra="allow")
    version: int
    created: str


class VersionsPublic(BaseModel):
    data: list[VersionSummary]


NONFINITE = Field(None, exclude_if=lambda flags: flags is None, description=(
    "Where a null stands for a non-finite number: member -> 'inf', '-inf' or 'nan' (d1_cm: "
    "'inf' is no inertial drag); docs/architecture.md, 'JSON: null and its flag'; absent when "
    "every number is finite."))


class FitPublic(BaseModel):
    """A stored fit, units in the names: k_g_s2, d1_cm, v0_cm_s, f0_dyn, stderr, model, ..."""

    model_config = ConfigDict(extra="allow")
    k_g_s2: float | None = Field(description="k [g/s^2].")
    d1_cm: float | None = Field(description="d1 [cm]; null with nonfinite.d1_cm = 'inf' when "
                                "the inertial term is not supported by the data.")
    v0_cm_s: float | None = Field(description="Impact speed v0 [cm/s].")
    f0_dyn: float | None = Field(description="Constant force f0 [dyn] (0 when not in the model).")
    stderr: dict[str, Any] = Field(description=(
        "Standard errors keyed by parameter name (k_g_s2, d1_cm, v0_cm_s, f0_dyn, ...)."))
    nonfinite: dict[str, Any] | None = NONFINITE
    model: str
    version: int | None = None
    trial_id: str | None = None
    status: VerdictStatus | None = Field(None, description=(
        "The fit's verdict: ok, warning or failed (null for fits made before verdicts)."))
    reasons: list[VerdictReason] = Field(default_factory=list, description="Why (code, severity, message).")
    stale: bool = Field(False, description="The trial's metadata changed since this fit.")


class JointFitPublic(BaseModel):
    """A joint fit: k_g_s2 and d1_cm shared, v0_cm_s one per trial, per_trial fits."""

    model_config = ConfigDict(extra="allow")
    k_g_s2: float | None = Field(description="Shared k [g/s^2].")
    d1_cm: float | None = Field(description="Shared d1 [cm] (null + nonfinite 'inf': no inertial drag).")
    f0_dyn: float | None = Field(description="Shared f0 [dyn].")
    v0_cm_s: list[float | None] = Field(description="Impact speed of each trial [cm/s].")
    stderr: dict[str, Any]
    nonfinite: dict[str, Any] | None = NONFINITE
    model: str
    consistent: bool | None = None
    trial_ids: list[str]
