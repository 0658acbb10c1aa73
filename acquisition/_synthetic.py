"""The synthetic camera: a physics-true striped rod through realistic optics."""

from __future__ import annotations

import math

import numpy as np

import fitting

from ._camera import Camera, check_positive
from ._optics import Optics, StripePrint, expected_signal, flicker, sense, stripe_snr
from ._recording import Recording
from ._scene import DropScene

_MAX_SUBSAMPLES = 64
DEFAULT_PROJECTILE = "steel_ball_2p54cm"  # the paper's reference projectile ...
DEFAULT_MEDIUM = "glass_beads"  # ... and medium
_SUBSAMPLE_PX = 0.2  # motion-blur sub-sample spacing [px]


def _lookup(catalogue: dict, value, kind: str):
    """(slug or None, catalogue object or value) for a slug or an object."""
    if value is None:
        return None, None
    if isinstance(value, str):
        slug = value.strip().lower()
        if slug not in catalogue:
            raise ValueError(
                f"unknown {kind} {value!r}; known: {', '.join(sorted(catalogue))}"
            )
        return slug, catalogue[slug]
    for slug, item in catalogue.items():
        if item is value or item == value:
            return slug, item
    return None, value


def sample_properties(projectile=None, medium=None, *, free_fall_cm=None, mass_g=None) -> dict:
    """The ``meta["sample"]`` dict for a projectile and medium (slugs or objects).

    Parameters
    ----------
    projectile : str or fitting.Projectile, optional
        A key of `fitting.PROJECTILES` or a Projectile.
    medium : str or fitting.Medium, optional
        A key of `fitting.MEDIA` or a Medium.
    free_fall_cm : float, cm, optional
    mass_g : float, g, optional
        Overrides the projectile's mass.

    Returns
    -------
    dict
        projectile, projectile_name, shape, diameter_cm, length_cm,
        density_g_cm3, mass_g, effective_diameter_cm, medium, medium_name,
        medium_density_g_cm3, repose_angle_deg, grain_size_mm, mu,
        free_fall_cm (None where unknown).
    """
    p_slug, proj = _lookup(fitting.PROJECTILES, projectile, "projectile")
    m_slug, med = _lookup(fitting.MEDIA, medium, "medium")
    grain = getattr(med, "grain_size_mm", None)
    sample = {
        "projectile": p_slug,
        "projectile_name": getattr(proj, "name", None),
        "shape": getattr(proj, "shape", None),
        "diameter_cm": getattr(proj, "diameter_cm", None),
        "length_cm": getattr(proj, "length_cm", None),
        "density_g_cm3": getattr(proj, "density_g_cm3", None),
        "mass_g": mass_g if mass_g is not None else getattr(proj, "mass_g", None),
        "effective_diameter_cm": getattr(proj, "effective_diameter_cm", None),
        "medium": m_slug,
        "medium_name": getattr(med, "name", None),
        "medium_density_g_cm3": getattr(med, "density_g_cm3", None),
        "repose_angle_deg": getattr(med, "repose_angle_deg", None),
        "grain_size_mm": list(grain) if isinstance(grain, (tuple, list)) else grain,
        "mu": getattr(med, "mu", None),
        "free_fall_cm": None if free_fall_cm is None else float(free_fall_cm),
    }
    return {k: (float(v) if isinstance(v, (np.floating, np.integer)) else v)
            for k, v in sample.items()}


class SyntheticCamera(Camera):
    """A camera filming the striped rod of a projectile dropped into a medium.

    Parameters
    ----------
    projectile : str or fitting.Projectile or None
        Key of `fitting.PROJECTILES` (or an object); default the 2.54 cm
        steel ball. None needs `mass_g`, `k` and `d1`.
    medium : str or fitting.Medium or None
        Key of `fitting.MEDIA` (or an object); default glass beads. None
        needs `k` and `d1`.
    free_fall_cm : float, cm
        Free-fall height h; the impact speed is sqrt(2 g h).
    mass_g, k, d1, f0 : float, optional
        Override the projectile's mass [g] and the drag from
        `fitting.predict_drag` (k [g/s^2], d1 [cm]) and add a constant
        force f0 [dyn].
    g : float, cm/s^2
    shallow : bool
        Shallow-penetration physics: while the projectile is less than half
        its diameter deep, the drag acts on the immersed part only
        (`fitting.shallow_impact_trajectory`, using the projectile's
        diameter and shape; needs `projectile`). Default False: constant k
        and d1 from contact, as before (existing recordings are unchanged).
    frame_rate_hz : float, Hz
    exposure_s : float, s, optional
        Default half the frame interval.
    t_start_s : float, s, optional
        Scene time of frame 0 relative to contact (negative: before it).
        Default: 15 % of the penetration time (at least 20 frames) before
        contact. Earlier than the release (-v0/g) shows the rod at rest first.
    optics : Optics, optional
        Scene and sensor model; fields may also be given as keywords.
    seed : int
        Seeds the printing errors, noise, flicker, drops and jitter.

    Notes
    -----
    Frame ``i`` of the camera's counter is exposed around ``t = i /
    frame_rate_hz`` (recording time, mid-exposure); its scene time is
    ``t_start_s + t``. Each `record` replays the same drop from frame 0, so
    a camera with a given seed always yields the same frames.
    """

    source = "synthetic"

    def __init__(self, projectile=DEFAULT_PROJECTILE, medium=DEFAULT_MEDIUM, *,
                 free_fall_cm: float = 10.0,
                 mass_g=None, k=None, d1=None, f0: float = 0.0, g: float = fitting.G_CM_S2,
                 shallow: bool = False, frame_rate_hz: float = 20_000.0, exposure_s=None, t_start_s=None,
                 optics: Optics | None = None, seed: int = 0, **optics_fields):
        super().__init__()
        if optics is None:
            optics = Optics(**optics_fields)
        elif optics_fields:
            optics = optics.replace(**optics_fields)
        if not isinstance(optics, Optics):
            raise TypeError(f"`optics` must be an Optics, got {type(optics).__name__}")
        self.optics = optics
        self.frame_rate_hz = check_positive("frame_rate_hz", frame_rate_hz, allow_none=False)
        self.exposure_s = check_positive("exposure_s", exposure_s)
        if self.exposure_s is None:
            self.exposure_s = 0.5 / self.frame_rate_hz
        if self.exposure_s > 1.0 / self.frame_rate_hz:
            raise ValueError(
                f"`exposure_s` must be <= 1/frame_rate_hz = {1 / self.frame_rate_hz:g} s, "
                f"got {self.exposure_s:g}"
            )
        self.bit_depth = optics.bit_depth
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"`seed` must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        _, proj = _lookup(fitting.PROJECTILES, projectile, "projectile")
        _, med = _lookup(fitting.MEDIA, medium, "medium")
        if mass_g is None:
            if proj is None:
                raise ValueError("give `projectile` or `mass_g`")
            mass_g = proj.mass_g
        if k is None or d1 is None:
            if proj is None or med is None:
                raise ValueError("give `projectile` and `medium`, or both `k` and `d1`")
            k_pred, d1_pred = fitting.predict_drag(proj, med, g=g)
            k = k_pred if k is None else k
            d1 = d1_pred if d1 is None else d1
        shape_options = {}
        if shallow:
            if proj is None:
                raise ValueError("`shallow` needs the projectile's diameter and shape: give `projectile`")
            shape_options = dict(shallow=True, diameter_cm=float(proj.diameter_cm), shape=proj.shape)
        self.scene = DropScene(float(free_fall_cm), float(mass_g), float(k), float(d1),
                               f0=float(f0), g=float(g), **shape_options)
        self.sample = sample_properties(proj, med, free_fall_cm=free_fall_cm, mass_g=float(mass_g))
        if t_start_s is None:
            t_start_s = -max(0.15 * self.scene.t_stop_s, 20.0 / self.frame_rate_hz)
        if not np.isfinite(t_start_s):
            raise ValueError(f"`t_start_s` must be finite, got {t_start_s}")
        self.t_start_s = float(t_start_s)
        seeds = np.random.SeedSequence(self.seed).spawn(2)
        self._print = StripePrint.from_optics(optics, np.random.default_rng(seeds[0]))
        self._recording_seed = seeds[1]
        self._start_recording()

    # Camera hooks -----------------------------------------------------------
    def _open(self) -> None:
        pass

    def _configure(self) -> None:
        if self.bit_depth != self.optics.bit_depth:
            self.optics = self.optics.replace(bit_depth=self.bit_depth)

    def _start_recording(self) -> None:
        # a fresh copy of the recording seed, so every recording replays the drop
        fresh = np.random.SeedSequence(self._recording_seed.entropy,
                                       spawn_key=self._recording_seed.spawn_key)
        noise, drops, jitter, lamp = fresh.spawn(4)
        self._noise_rng = np.random.default_rng(noise)
        self._drop_rng = np.random.default_rng(drops)
        self._jitter_rng = np.random.default_rng(jitter)
        self._lamp_rng = np.random.default_rng(lamp)
        self._next_id = 0

    def _default_n_frames(self) -> int:
        margin = max(0.1 * self.scene.t_stop_s, 20.0 / self.frame_rate_hz)
        return int(math.ceil((self.scene.t_stop_s + margin - self.t_start_s) * self.frame_rate_hz))

    def _read_block(self, n: int):
        ids = self._next_ids(n)
        t_rec = ids / self.frame_rate_hz
        frames = self.render(t_rec)
        stamps = t_rec
        if self.optics.timestamp_jitter_s:
            stamps = t_rec + self.optics.timestamp_jitter_s * self._jitter_rng.standard_normal(n)
        return list(frames), list(stamps), list(ids)

    def _next_ids(self, n: int) -> np.ndarray:
        """Delivered frame ids: the counter skips dropped frames."""
        ids = []
        p = self.optics.drop_probability
        while len(ids) < n:
            candidates = self._next_id + np.arange(n)
            self._next_id += n
            if p:
                candidates = candidates[self._drop_rng.random(n) >= p]
            ids.extend(candidates.tolist())
        surplus = len(ids) - n
        if surplus:
            self._next_id = ids[n]  # undelivered candidates are captured next time
            ids = ids[:n]
        return np.asarray(ids, dtype=np.int64)

    # rendering ------------------------------------------------------------------
    def render(self, t_rec_s) -> np.ndarray:
        """Frames exposed around recording times `t_rec_s` (no drops, no jitter).

        Parameters
        ----------
        t_rec_s : (n,) array_like of float, s
            Mid-exposure times on the recording's axis (frame i at i/rate).

        Returns
        -------
        (n, rows, cols) ndarray: uint8 (8-bit), uint16 (10-16 bit) or float64.
        """
        t_rec = np.atleast_1d(np.asarray(t_rec_s, dtype=np.float64))
        optics = self.optics
        tau = self.t_start_s + t_rec
        if optics.motion_blur:
            _, v = self.scene.state(tau)
            blur_px = np.max(np.abs(v)) * self.exposure_s / optics.cm_per_px if tau.size else 0
            n_sub = int(np.clip(math.ceil(blur_px / _SUBSAMPLE_PX), 1, _MAX_SUBSAMPLES))
        else:
            n_sub = 1
        offsets = ((np.arange(n_sub) + 0.5) / n_sub - 0.5) * self.exposure_s
        if not optics.motion_blur:
            offsets = np.zeros(1)
        z, _ = self.scene.state(tau[:, None] + offsets[None, :])
        shift_px = -z / optics.cm_per_px
        bright = self._print.row_profile(shift_px, optics.rows).mean(axis=1)
        lamp = flicker(optics, t_rec, self._lamp_rng)
        signal = expected_signal(optics, bright, lamp)
        return sense(optics, signal, self._noise_rng)

    def _recording_meta(self, frame_ids: np.ndarray, timestamps_s: np.ndarray) -> dict:
        t_true = frame_ids / self.frame_rate_hz
        z, v = self.scene.state(self.t_start_s + t_true)
        t_contact = -self.t_start_s
        truth = self.scene.to_dict()
        truth.update(
            t_s=t_true,
            z_cm=z,
            v_cm_s=v,
            t_contact_s=t_contact,
            t_release_s=t_contact + self.scene.t_release_s,
            t_stop_s=t_contact + self.scene.t_stop_s,
            contact_index=int(np.searchsorted(t_true, t_contact)),
            stop_index=int(np.searchsorted(t_true, t_contact + self.scene.t_stop_s)),
            snr=stripe_snr(self.optics),
            snr_definition="stripe contrast / noise at mean stripe level, rod centre",
            z_axis="up positive, 0 at the surface; rod shift in rows = -z / cm_per_px",
        )
        return {
            "timestamp_source": "synthetic clock"
            + (" with jitter" if self.optics.timestamp_jitter_s else ""),
            "cm_per_px": self.optics.cm_per_px,
            "stripe_pitch_cm": self.optics.stripe_pitch_cm,
            "bit_depth": self.optics.bit_depth,
            "optics": self.optics.to_dict(),
            "seed": self.seed,
            "t_start_s": self.t_start_s,
            "sample": dict(self.sample),
            "truth": truth,
        }


def synthetic_recording(projectile, medium, *, free_fall_cm: float, n_frames=None,
                        frame_rate_hz: float = 20_000.0, seed: int = 0,
                        progress=None, **options) -> Recording:
    """Record one synthetic drop: the convenience wrapper of `SyntheticCamera`.

    Parameters
    ----------
    projectile, medium : str or catalogue objects
        Keys of `fitting.PROJECTILES` and `fitting.MEDIA`.
    free_fall_cm : float, cm
        Free-fall height.
    n_frames : int, optional
        Default: from `t_start_s` until the projectile rests, plus a margin.
    frame_rate_hz : float, Hz
    seed : int
    progress : callable(done, total), optional
    **options
        Any other `SyntheticCamera` keyword (mass_g, k, d1, f0, g, shallow,
        exposure_s, t_start_s, optics) or `Optics` field (rows, cols,
        cm_per_px, bit_depth, shot_noise, ...).

    Returns
    -------
    Recording
        With ``meta["truth"]`` (true t_s, z_cm, v_cm_s per frame and the
        parameters) and ``meta["sample"]``.

    Examples
    --------
    >>> rec = synthetic_recording("steel_ball_2p54cm", "glass_beads", free_fall_cm=5.0,
    ...                           n_frames=4, rows=32, cols=8, rod_width_px=4.0)
    >>> rec.frames.shape, rec.frames.dtype.name
    ((4, 32, 8), 'uint16')
    >>> round(rec.meta["truth"]["v0_cm_s"] ** 2 / (2 * 980.0), 9)  # v0^2 = 2 g h
    5.0
    """
    with SyntheticCamera(projectile, medium, free_fall_cm=free_fall_cm,
                         frame_rate_hz=frame_rate_hz, seed=seed, **options) as camera:
        return camera.record(n_frames, progress=progress)
