"""Realistic printed-rod scenes for tests and benchmarks, with truth and CRLB.

A family of seeded synthetic recordings that resemble a printed rod rather
than a perfect grating: every stripe edge placed with an independent random
error of 1-2 % of the pitch, a duty cycle drawn in 0.45-0.55, ink darkness
varying a few percent from stripe to stripe, a slow illumination gradient
fixed in the camera frame (tilt, curvature and column fall-off) while the
print moves through it, 0.5 % frame-to-frame flicker, shot plus read noise
at a chosen SNR (5-100), 8- or 12-bit quantisation, motion blur (exposure
half the frame interval), dropped frames, rods that travel several fields of
view (drops from 0 to 85 cm) and a projectile held at rest then released.
Each scene keeps its truth (z in cm and px) and the per-frame Cramer-Rao
lower bound of the rod's position given that frame's pixels.

The scenes are rendered by the synthetic camera (`SyntheticCamera`); their
random print and illumination parameters come from the scene's seed, so
nothing downstream can be tuned on one particular print.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._optics import Optics, column_profile, expected_signal, row_illumination
from ._recording import Recording
from ._synthetic import SyntheticCamera

_CONTRAST = 0.60  # bright - dark level, fraction of full well
_MEAN_LEVEL = 0.42  # mean stripe level, fraction of full well
_READ_SHARE = 0.3  # read-noise variance / shot-noise variance at the mean level
_CM_PER_PX = 0.0035

# name -> (family, projectile, free fall [cm], SNR, bit depth, frame rate [Hz], extra)
SCENES = {
    "steel-40cm": ("fall", "steel_ball_2p54cm", 40.0, 25.0, 12, 20_000.0, {}),
    "steel-85cm": ("fall", "steel_ball_2p54cm", 85.0, 50.0, 8, 40_000.0, {}),
    "pp-20cm": ("fall", "hollow_pp_ball", 20.0, 25.0, 8, 20_000.0, {}),
    "steel-5cm-dropped": ("dropped", "steel_ball_2p54cm", 5.0, 25.0, 12, 20_000.0,
                          {"drop_probability": 0.03}),
    "steel-rest-release": ("rest-release", "steel_ball_2p54cm", 3.0, 25.0, 12, 20_000.0,
                           {"hold_s": 0.01}),
    "steel-surface-release": ("rest-release", "steel_ball_2p54cm", 0.0, 25.0, 12, 20_000.0,
                              {"hold_s": 0.005}),
    "steel-40cm-snr6": ("snr", "steel_ball_2p54cm", 40.0, 6.0, 8, 20_000.0, {}),
    "steel-20cm-snr5": ("snr", "steel_ball_2p54cm", 20.0, 5.0, 8, 20_000.0, {}),
    "steel-20cm-snr100": ("snr", "steel_ball_2p54cm", 20.0, 100.0, 12, 20_000.0, {}),
}
"""The scene catalogue: name -> (family, projectile, free_fall_cm, snr, bit_depth,
frame_rate_hz, extra). Families: "fall" (the rod travels several fields of
view), "dropped" (3 % of frames dropped), "rest-release" (held at rest, then
released; from 0 cm: released at the surface), "snr" (SNR 5, 6 and 100)."""


@dataclass(frozen=True)
class RealisticScene:
    """One realistic scene: its recording, the truth and the per-frame bound.

    Attributes
    ----------
    name, family : str
        Catalogue name and family (see `SCENES`).
    recording : Recording
        Frames, timestamps (dropped frames skip), ids and meta (with
        ``meta["truth"]`` and ``meta["scene"]``).
    z_cm, z_px : (n,) ndarray, cm and px
        True position of the rod (up positive, 0 at the surface) at each
        delivered frame's mid-exposure; ``z_px = z_cm / cm_per_px``.
    shift_px : (n,) ndarray, px
        True pattern shift toward larger rows since the first frame
        (``-(z_px - z_px[0])``), what `velocimetry.displacements_px` measures.
    crlb_px, crlb_cm : (n,) ndarray, px and cm
        Cramer-Rao lower bound of each frame's position given its pixels
        (shot + read + quantisation noise, print, light and blur known).
    snr : float
        Stripe contrast over the noise at the mean stripe level (`stripe_snr`).
    cm_per_px, stripe_pitch_cm, frame_interval_s : float
    params : dict
        The drawn print and illumination parameters (JSON-safe).
    """

    name: str
    family: str
    recording: Recording
    z_cm: np.ndarray
    z_px: np.ndarray
    shift_px: np.ndarray
    crlb_px: np.ndarray
    crlb_cm: np.ndarray
    snr: float
    cm_per_px: float
    stripe_pitch_cm: float
    frame_interval_s: float
    params: dict = field(default_factory=dict)


def full_well_for_snr(snr: float, bit_depth: int | None, *, read_share: float = _READ_SHARE) -> float:
    """Full well [e] that gives ``stripe_snr == snr`` with the scene's levels.

    With contrast c F and mean level m F electrons, read variance
    ``read_share * m F`` and quantisation (F / full_scale)^2 / 12:
    ``snr^2 = c^2 F^2 / ((1 + read_share) m F + F^2 / (12 full_scale^2))``.
    """
    full_scale = 2 ** (bit_depth or 16) - 1
    denominator = _CONTRAST**2 - snr**2 / (12.0 * full_scale**2)
    if denominator <= 0:
        raise ValueError(f"`snr` {snr} is beyond {bit_depth}-bit quantisation")
    return snr**2 * (1.0 + read_share) * _MEAN_LEVEL / denominator


def scene_optics(snr: float, bit_depth: int, rng: np.random.Generator, **fields) -> Optics:
    """Realistic print and camera-fixed illumination drawn from ``rng`` at ``snr``."""
    pitch_px = rng.uniform(7.3, 9.8)
    while abs(pitch_px - round(pitch_px)) < 0.15:  # the learned templates' easy case is not required
        pitch_px = rng.uniform(7.3, 9.8)
    full_well = full_well_for_snr(snr, bit_depth)
    read_e = np.sqrt(_READ_SHARE * _MEAN_LEVEL * full_well)
    values = dict(
        rows=512, cols=48, cm_per_px=_CM_PER_PX, stripe_pitch_cm=pitch_px * _CM_PER_PX,
        duty_cycle=rng.uniform(0.45, 0.55), stripe_phase_cm=rng.uniform(0, pitch_px) * _CM_PER_PX,
        rod_width_px=24.0, rod_center_col=24.0 + rng.uniform(-0.5, 0.5),
        edge_blur_px=rng.uniform(0.3, 0.8), print_jitter_px=rng.uniform(0.01, 0.02) * pitch_px,
        ink_variation=rng.uniform(0.02, 0.05),
        background=0.03, dark_level=_MEAN_LEVEL - _CONTRAST / 2, bright_level=_MEAN_LEVEL + _CONTRAST / 2,
        illumination_rows=rng.uniform(0.1, 0.3), illumination_tilt=rng.uniform(-0.15, 0.15),
        illumination_cols=rng.uniform(0.2, 0.4), flicker_amplitude=0.0, flicker_rms=0.005,
        motion_blur=True, shot_noise=True, full_well_e=full_well, read_noise_e=read_e,
        bit_depth=bit_depth,
    )
    values.update(fields)
    return Optics(**values)


def frame_crlb_px(camera: SyntheticCamera, t_rec_s: np.ndarray, *, chunk: int = 256) -> np.ndarray:
    """Per-frame CRLB [px] of the rod's shift from all pixels of the frame.

    Fisher information ``sum_pixels (d mu / d shift)^2 / var`` with the
    expected counts ``mu`` (motion blur included: the whole exposure moves
    with the shift) and the sensor's variance (shot, read, 1/12 count^2
    quantisation); flicker is taken at its mean.
    """
    optics = camera.optics
    printed = camera._print  # read-only: the camera's own print realisation
    t_rec = np.asarray(t_rec_s, dtype=float)
    coverage, shading = column_profile(optics)
    light = row_illumination(optics)
    gain = optics.full_scale / optics.full_well_e  # counts per electron
    quantisation = 1.0 / 12.0 if optics.bit_depth is not None else 0.0
    out = np.empty(t_rec.size)
    for start in range(0, t_rec.size, chunk):
        tau = camera.t_start_s + t_rec[start : start + chunk]
        _, v = camera.scene.state(tau)
        blur_px = np.max(np.abs(v)) * camera.exposure_s / optics.cm_per_px if optics.motion_blur else 0.0
        n_sub = int(np.clip(np.ceil(blur_px / 0.4), 1, 32))
        offsets = ((np.arange(n_sub) + 0.5) / n_sub - 0.5) * (camera.exposure_s if optics.motion_blur else 0.0)
        z, _ = camera.scene.state(tau[:, None] + offsets[None, :])
        shift = -z / optics.cm_per_px
        bright = printed.row_profile(shift, optics.rows).mean(axis=1)
        slope = printed.row_slope(shift, optics.rows).mean(axis=1)
        signal = expected_signal(optics, bright, np.ones(tau.size))  # fraction of full well
        dsignal = ((optics.bright_level - optics.dark_level) * slope * light)[:, :, None] * (coverage * shading)
        electrons = signal * optics.full_well_e
        variance = gain**2 * ((electrons if optics.shot_noise else 0.0) + optics.read_noise_e**2) + quantisation
        fisher = np.sum((dsignal * optics.full_well_e * gain) ** 2 / variance, axis=(1, 2))
        out[start : start + tau.size] = 1.0 / np.sqrt(fisher)
    return out


def realistic_scene(name: str, *, seed: int = 0, n_frames: int = 2000, progress=None) -> RealisticScene:
    """Render one scene of `SCENES` (seeded) with its truth and per-frame CRLB.

    Parameters
    ----------
    name : str
        A key of `SCENES`.
    seed : int
        Seeds the print, illumination, noise, flicker and drops.
    n_frames : int
        Delivered frames (>= 2); frames after the stop show the rod at rest.
    progress : callable(done, total), optional
        Passed to the camera's `record`.

    Returns
    -------
    RealisticScene

    Examples
    --------
    >>> scene = realistic_scene("steel-40cm", seed=1, n_frames=50)
    >>> scene.recording.frames.shape, scene.recording.frames.dtype.name
    ((50, 512, 48), 'uint16')
    >>> bool(np.all(scene.crlb_px > 0)) and bool(np.allclose(scene.z_px * scene.cm_per_px, scene.z_cm))
    True
    """
    if name not in SCENES:
        raise ValueError(f"`name` must be one of {sorted(SCENES)}, got {name!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"`seed` must be a non-negative integer, got {seed!r}")
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 2:
        raise ValueError(f"`n_frames` must be an integer >= 2, got {n_frames!r}")
    family, projectile, free_fall_cm, snr, bit_depth, rate_hz, extra = SCENES[name]
    extra = dict(extra)
    index = sorted(SCENES).index(name)
    draw, camera_seed = np.random.SeedSequence([int(seed), index]).generate_state(2)
    rng = np.random.default_rng(int(draw))
    hold_s = extra.pop("hold_s", None)
    optics = scene_optics(snr, bit_depth, rng, **extra)
    options = {}
    if hold_s is not None:  # start while held: before the release (at -v0/g from contact)
        v0 = np.sqrt(2 * 980.0 * free_fall_cm)
        options["t_start_s"] = -v0 / 980.0 - hold_s
    with SyntheticCamera(projectile, "glass_beads", free_fall_cm=free_fall_cm, frame_rate_hz=rate_hz,
                         optics=optics, seed=int(camera_seed) % (2**31), **options) as camera:
        recording = camera.record(int(n_frames), progress=progress)
        t_true = np.asarray(recording.frame_ids, dtype=float) / rate_hz
        crlb = frame_crlb_px(camera, t_true)
        snr_value = float(recording.meta["truth"]["snr"])
    z_cm = np.asarray(recording.meta["truth"]["z_cm"], dtype=float)
    z_px = z_cm / optics.cm_per_px
    params = {k: optics.to_dict()[k] for k in (
        "stripe_pitch_cm", "duty_cycle", "edge_blur_px", "print_jitter_px", "ink_variation",
        "illumination_rows", "illumination_tilt", "illumination_cols", "flicker_rms",
        "full_well_e", "read_noise_e", "bit_depth", "drop_probability")}
    params.update(pitch_px=optics.pitch_px, projectile=projectile, free_fall_cm=free_fall_cm,
                  frame_rate_hz=rate_hz, seed=int(seed))
    recording.meta["scene"] = {"name": name, "family": family, **params}
    return RealisticScene(
        name=name, family=family, recording=recording, z_cm=z_cm, z_px=z_px,
        shift_px=-(z_px - z_px[0]), crlb_px=crlb, crlb_cm=crlb * optics.cm_per_px, snr=snr_value,
        cm_per_px=optics.cm_per_px, stripe_pitch_cm=optics.stripe_pitch_cm,
        frame_interval_s=1.0 / rate_hz, params=params,
    )


def realistic_scenes(*, seed: int = 0, n_frames: int = 2000, names=None) -> dict:
    """Every scene of `SCENES` (or those in ``names``): name -> RealisticScene."""
    names = sorted(SCENES) if names is None else list(names)
    return {name: realistic_scene(name, seed=seed, n_frames=n_frames) for name in names}
