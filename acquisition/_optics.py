"""The optics and sensor model of the synthetic camera (pure functions).

Only the striped rod is rendered. Along the rod (image rows) the printed
pattern is a square wave of pitch ``stripe_pitch_cm`` and duty cycle
``duty_cycle`` whose edges are blurred by a Gaussian of ``edge_blur_px`` and
displaced by seeded per-edge printing errors (indexed by stripe, so they move
with the rod); optionally each dark (inked) stripe's darkness varies too
(``ink_variation``). Each pixel integrates the pattern exactly over its area (the
antiderivative of a Gaussian-blurred step is closed-form), and motion blur
averages that over sub-samples of the trajectory within the exposure. The
1-D row profile of each frame is then broadcast across the rod's columns
with a smooth, separable illumination profile and a per-frame flicker, and
turned into counts by a Poisson shot-noise + Gaussian read-noise sensor with
quantisation and clipping.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

_TABLE_BITS = 16  # printing errors repeat every 65536 stripes (~5 m of rod)
_INV_SQRT_2PI = 1.0 / np.sqrt(2.0 * np.pi)
POISSON_EXACT_BELOW_E = 100.0  # shot noise is drawn exactly below this mean [electrons]


@dataclass(frozen=True)
class Optics:
    """Scene, lens and sensor settings of the synthetic camera.

    Every effect has an "off" value (0, False or None) noted below.

    Attributes
    ----------
    rows, cols : int
        Frame size [px]; the rod runs along the rows.
    cm_per_px : float, cm/px
        Image scale.
    stripe_pitch_cm : float, cm
        Period of the printed stripes (default 0.03 cm = 8.57 px).
    duty_cycle : float
        Bright fraction of each period, in (0, 1).
    stripe_phase_cm : float, cm
        Position of a bright stripe's leading edge when the rod is at z = 0.
    rod_width_px, rod_center_col : float, px
        Rod width and centre column (None: centred); the rod's column edges
        are area-integrated too.
    edge_blur_px : float, px
        Gaussian sigma of the printed edges (0: sharp).
    print_jitter_px : float, px
        RMS error of each printed edge position (0: perfect print).
    ink_variation : float
        Relative RMS, stripe to stripe, of each inked (dark) stripe's
        contrast: dark stripe j reflects ``dark - (bright - dark) e_j`` with
        seeded ``e_j ~ N(0, ink_variation)`` moving with the rod (0: uniform ink).
    background, dark_level, bright_level : float, fraction of full well
        Mean signal of the dark background, dark and bright stripes.
    illumination_rows : float
        Depth of the smooth (parabolic, off-centre) illumination fall-off
        along the rows (0: flat); fixed in the camera frame.
    illumination_tilt : float
        Linear illumination gradient along the rows, camera-fixed: relative
        change from the frame's centre to its bottom row (the top gets the
        opposite; 0: none).
    illumination_cols : float
        Depth of the shading across the (cylindrical) rod (0: flat).
    flicker_amplitude, flicker_hz : float, -, Hz
        Sinusoidal lamp flicker (relative amplitude; 0: off).
    flicker_rms : float
        Random frame-to-frame flicker (relative RMS; 0: off).
    motion_blur : bool
        Integrate the pattern over the exposure (False: snapshot at mid-exposure).
    shot_noise : bool
        Poisson photo-electron noise (see `sense`).
    exact_poisson : bool
        Draw every pixel's shot noise from the Poisson law itself (slower);
        by default only means below 100 e are, the rest by the normal law
        with the same mean and variance.
    full_well_e : float, electrons
        Signal that maps to full scale.
    read_noise_e : float, electrons
        Gaussian read noise (0: off).
    bit_depth : {8, 10, 12, 16} or None
        Quantisation with clipping; None gives float64 counts on the 16-bit scale
        without rounding or clipping.
    drop_probability : float
        Chance that each frame is dropped (ids and timestamps skip; 0: off).
    timestamp_jitter_s : float, s
        RMS error of the recorded timestamps (0: exact).
    """

    rows: int = 512
    cols: int = 48
    cm_per_px: float = 0.0035
    stripe_pitch_cm: float = 0.03
    duty_cycle: float = 0.5
    stripe_phase_cm: float = 0.0
    rod_width_px: float = 24.0
    rod_center_col: float | None = None
    edge_blur_px: float = 0.6
    print_jitter_px: float = 0.12
    ink_variation: float = 0.0
    background: float = 0.03
    dark_level: float = 0.12
    bright_level: float = 0.72
    illumination_rows: float = 0.2
    illumination_cols: float = 0.3
    illumination_tilt: float = 0.0
    flicker_amplitude: float = 0.01
    flicker_hz: float = 120.0
    flicker_rms: float = 0.005
    motion_blur: bool = True
    shot_noise: bool = True
    exact_poisson: bool = False
    full_well_e: float = 16000.0
    read_noise_e: float = 12.0
    bit_depth: int | None = 12
    drop_probability: float = 0.0
    timestamp_jitter_s: float = 0.0

    def __post_init__(self):
        for name in ("rows", "cols"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"`{name}` must be an integer >= 1, got {value!r}")
        for name in ("cm_per_px", "stripe_pitch_cm", "rod_width_px", "full_well_e"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"`{name}` must be > 0, got {value}")
        for name in ("edge_blur_px", "print_jitter_px", "ink_variation", "background", "dark_level",
                     "bright_level", "illumination_rows", "illumination_cols",
                     "flicker_amplitude", "flicker_hz", "flicker_rms", "read_noise_e",
                     "timestamp_jitter_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"`{name}` must be >= 0, got {value}")
        if not 0 < self.duty_cycle < 1:
            raise ValueError(f"`duty_cycle` must be in (0, 1), got {self.duty_cycle}")
        if not 0 <= self.drop_probability < 1:
            raise ValueError(f"`drop_probability` must be in [0, 1), got {self.drop_probability}")
        for name in ("illumination_rows", "illumination_cols"):
            if getattr(self, name) >= 1:
                raise ValueError(f"`{name}` must be < 1, got {getattr(self, name)}")
        if not np.isfinite(self.illumination_tilt) or (
                self.illumination_tilt and abs(self.illumination_tilt) + self.illumination_rows >= 1):
            raise ValueError(
                "`illumination_tilt` must be finite with |tilt| + illumination_rows < 1 "
                f"(light stays positive), got {self.illumination_tilt}"
            )
        if self.ink_variation >= 0.2:
            raise ValueError(f"`ink_variation` must be < 0.2, got {self.ink_variation}")
        if self.bit_depth not in (8, 10, 12, 16, None):
            raise ValueError(f"`bit_depth` must be 8, 10, 12, 16 or None, got {self.bit_depth}")
        if 6.0 * self.edge_blur_px + self.jitter_bound_px > self.pitch_px:
            raise ValueError(
                f"`edge_blur_px` must be <= (pitch - jitter bound)/6 = "
                f"{(self.pitch_px - self.jitter_bound_px) / 6:.3g} px, got {self.edge_blur_px}"
            )

    @property
    def pitch_px(self) -> float:
        """Stripe pitch [px]."""
        return self.stripe_pitch_cm / self.cm_per_px

    @property
    def jitter_bound_px(self) -> float:
        """Printing errors are clipped to +- this [px] (keeps stripes separate)."""
        return min(3.0 * self.print_jitter_px,
                   0.2 * min(self.duty_cycle, 1 - self.duty_cycle) * self.pitch_px)

    @property
    def full_scale(self) -> int:
        """Largest count of the sensor (2**bit_depth - 1; 16-bit when None)."""
        return 2 ** (self.bit_depth or 16) - 1

    def replace(self, **changes) -> "Optics":
        """A copy with some fields changed (checked again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON-safe settings."""
        return {k: (v.item() if isinstance(v, np.generic) else v)
                for k, v in dataclasses.asdict(self).items()}


@dataclass(frozen=True)
class StripePrint:
    """The printed stripe pattern along the rod, in px of the image.

    Stripe j is bright on [a_j, b_j): a_j = phase + j P + err_a, b_j = a_j +
    duty P + err_b - err_a, with errors from a seeded table indexed j mod 2^16.
    With ``ink`` (e_j, same indexing), the inked gap [b_j, a_{j+1}) is darker
    by e_j in units of the stripe contrast; ``ink_partial`` holds the
    cumulative ``sum_{i<r} e_i len_i`` of the gaps' lengths.
    """

    pitch_px: float
    duty: float
    phase_px: float
    blur_px: float
    err_lead: np.ndarray
    err_trail: np.ndarray
    partial: np.ndarray  # partial[r] = sum_{i<r} (err_trail_i - err_lead_i)
    ink: np.ndarray | None = None  # e_j: extra darkness of gap j (contrast units)
    ink_partial: np.ndarray | None = None  # sum_{i<r} e_i * length of gap i

    @classmethod
    def from_optics(cls, optics: Optics, rng: np.random.Generator) -> "StripePrint":
        size = 2**_TABLE_BITS
        bound = optics.jitter_bound_px
        errors = rng.normal(0.0, 1.0, (2, size)) * optics.print_jitter_px
        errors = np.clip(errors, -bound, bound)
        partial = np.concatenate([[0.0], np.cumsum(errors[1] - errors[0])])
        ink = ink_partial = None
        if optics.ink_variation:  # drawn after the edges: prints without ink variation unchanged
            ink = np.clip(rng.normal(0.0, optics.ink_variation, size), -0.5, 0.5)
            pitch = optics.pitch_px
            gap = pitch * (1.0 - optics.duty_cycle) + np.roll(errors[0], -1) - errors[1]
            ink_partial = np.concatenate([[0.0], np.cumsum(ink * gap)])
        return cls(optics.pitch_px, optics.duty_cycle, optics.stripe_phase_cm / optics.cm_per_px,
                   optics.edge_blur_px, errors[0], errors[1], partial, ink, ink_partial)

    def _bright_before(self, j: np.ndarray) -> np.ndarray:
        """Total bright length of stripes i < j (relative to stripe 0) [px]."""
        size = self.err_lead.size
        q, r = np.divmod(j, size)
        return j * self.duty * self.pitch_px + q * self.partial[-1] + self.partial[r]

    def _ramp(self, x: np.ndarray) -> np.ndarray:
        """Antiderivative of a blurred unit step at 0: integral of Phi(s/sigma) ds."""
        if self.blur_px == 0:
            return np.maximum(x, 0.0)
        u = x / self.blur_px
        return x * ndtr(u) + self.blur_px * _INV_SQRT_2PI * np.exp(-0.5 * u * u)

    def bright_length(self, u_px: np.ndarray) -> np.ndarray:
        """Bright length of the pattern from the rod origin up to rod coordinate u [px]."""
        j0 = np.floor((u_px - self.phase_px) / self.pitch_px).astype(np.int64)
        total = self._bright_before(j0 - 1)
        size = self.err_lead.size
        for offset in (-1, 0, 1):
            j = j0 + offset
            index = np.mod(j, size)
            lead = self.phase_px + j * self.pitch_px + self.err_lead[index]
            trail = self.phase_px + j * self.pitch_px + self.duty * self.pitch_px + self.err_trail[index]
            total = total + self._ramp(u_px - lead) - self._ramp(u_px - trail)
        return total

    def _step(self, x: np.ndarray) -> np.ndarray:
        """A blurred unit step at 0 (the derivative of `_ramp`)."""
        if self.blur_px == 0:
            return (x >= 0).astype(np.float64)
        return ndtr(x / self.blur_px)

    def _ink_terms(self, u_px: np.ndarray, ramp):
        """Sum over the gaps near u of e_j * (ramp(u - trail_j) - ramp(u - lead_j+1)).

        Gaps further below are saturated (6 blur + jitter bound <= pitch) and
        gaps further above not yet reached.
        """
        size = self.ink.size
        p = self.pitch_px
        first = np.floor((u_px - self.phase_px) / p).astype(np.int64) - 1
        total = 0.0
        for offset in (0, 1, 2):
            j = first + offset
            index = np.mod(j, size)
            trail = self.phase_px + j * p + self.duty * p + self.err_trail[index]
            lead_next = self.phase_px + (j + 1) * p + self.err_lead[np.mod(j + 1, size)]
            total = total + self.ink[index] * (ramp(u_px - trail) - ramp(u_px - lead_next))
        return first, total

    def ink_length(self, u_px: np.ndarray) -> np.ndarray:
        """Ink-weighted dark length ``int_0^u e(s) [s in a gap] ds`` [px] (0 without ink)."""
        if self.ink is None:
            return np.zeros_like(np.asarray(u_px, dtype=np.float64))
        first, local = self._ink_terms(u_px, self._ramp)
        q, r = np.divmod(first, self.ink.size)
        return q * self.ink_partial[-1] + self.ink_partial[r] + local

    def density(self, u_px: np.ndarray) -> np.ndarray:
        """Effective bright fraction at rod coordinate u: d/du of the cumulative length."""
        j0 = np.floor((u_px - self.phase_px) / self.pitch_px).astype(np.int64)
        size = self.err_lead.size
        total = 0.0
        for offset in (-1, 0, 1):
            j = j0 + offset
            index = np.mod(j, size)
            lead = self.phase_px + j * self.pitch_px + self.err_lead[index]
            trail = self.phase_px + j * self.pitch_px + self.duty * self.pitch_px + self.err_trail[index]
            total = total + self._step(u_px - lead) - self._step(u_px - trail)
        if self.ink is not None:
            total = total - self._ink_terms(u_px, self._step)[1]
        return total

    def row_slope(self, shift_px: np.ndarray, rows: int) -> np.ndarray:
        """Derivative of `row_profile` with respect to the shift (..., rows) [1/px]."""
        edges = np.arange(rows + 1, dtype=np.float64)
        rho = self.density(edges - np.asarray(shift_px, dtype=np.float64)[..., None])
        return -np.diff(rho, axis=-1)

    def row_profile(self, shift_px: np.ndarray, rows: int) -> np.ndarray:
        """Bright fraction of each pixel row for rod shifts (..., ) -> (..., rows).

        Pixel row r covers image rows [r, r + 1); a rod shifted down by
        ``shift_px`` shows it rod coordinates [r - shift, r + 1 - shift).
        With ink variation it is the effective fraction: bright fraction
        minus the ink-weighted dark length (reflectance ``dark + (bright -
        dark) * fraction``).
        """
        edges = np.arange(rows + 1, dtype=np.float64)
        u = edges - np.asarray(shift_px, dtype=np.float64)[..., None]
        cumulative = self.bright_length(u)
        if self.ink is not None:
            cumulative = cumulative - self.ink_length(u)
        return np.diff(cumulative, axis=-1)


def column_profile(optics: Optics) -> tuple[np.ndarray, np.ndarray]:
    """Rod coverage of each column (area-integrated) and the rod's shading."""
    centre = optics.cols / 2.0 if optics.rod_center_col is None else optics.rod_center_col
    half = optics.rod_width_px / 2.0
    left = np.arange(optics.cols, dtype=np.float64)
    coverage = np.clip(np.minimum(left + 1, centre + half) - np.maximum(left, centre - half), 0, 1)
    offset = (left + 0.5 - centre) / half
    shading = 1.0 - optics.illumination_cols * np.clip(offset, -1, 1) ** 2
    return coverage, shading


def row_illumination(optics: Optics) -> np.ndarray:
    """Smooth camera-fixed illumination along the rows (off-centre parabola, tilt)."""
    rows = np.arange(optics.rows, dtype=np.float64) + 0.5
    peak = 0.42 * optics.rows
    light = 1.0 - optics.illumination_rows * ((rows - peak) / (0.58 * optics.rows)) ** 2
    if optics.illumination_tilt:
        light = light + optics.illumination_tilt * (2.0 * rows / optics.rows - 1.0)
    return light


def flicker(optics: Optics, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Relative lamp intensity per frame (1 when flicker is off)."""
    t_s = np.asarray(t_s, dtype=np.float64)
    factor = 1.0 + optics.flicker_amplitude * np.sin(2 * np.pi * optics.flicker_hz * t_s + 0.7)
    if optics.flicker_rms:
        factor = factor + optics.flicker_rms * rng.standard_normal(t_s.shape)
    return factor


def expected_signal(optics: Optics, bright_fraction: np.ndarray, lamp: np.ndarray) -> np.ndarray:
    """Mean signal [fraction of full well] of frames (n, rows, cols)."""
    reflect = optics.dark_level + (optics.bright_level - optics.dark_level) * bright_fraction
    rows = reflect * row_illumination(optics) * lamp[:, None]
    coverage, shading = column_profile(optics)
    return optics.background * (1.0 - coverage) + rows[:, :, None] * (coverage * shading)


def sense(optics: Optics, signal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Photo-electrons with shot and read noise, converted to quantised counts.

    Shot noise is Poisson: drawn exactly where the mean is below
    `POISSON_EXACT_BELOW_E` electrons (or everywhere with
    ``optics.exact_poisson``), and elsewhere by its normal approximation with
    the same mean and variance (skewness below 10 %), drawn together with the
    read noise, which makes the sensor model several times faster.
    """
    electrons = np.maximum(signal * optics.full_well_e, 0.0)
    read_variance = optics.read_noise_e**2
    if optics.shot_noise and optics.exact_poisson:
        electrons = rng.poisson(electrons).astype(np.float64)
        sigma = optics.read_noise_e
    elif optics.shot_noise:
        low = electrons < POISSON_EXACT_BELOW_E
        sigma = np.sqrt(np.where(low, 0.0, electrons) + read_variance)
        if low.any():
            electrons[low] = rng.poisson(electrons[low])
    else:
        sigma = optics.read_noise_e
    if np.any(sigma):
        electrons += sigma * rng.standard_normal(electrons.shape)
    counts = electrons * (optics.full_scale / optics.full_well_e)
    if optics.bit_depth is None:
        return counts
    dtype = np.uint8 if optics.bit_depth == 8 else np.uint16
    np.rint(counts, out=counts)
    np.clip(counts, 0, optics.full_scale, out=counts)
    return counts.astype(dtype)


def stripe_snr(optics: Optics) -> float:
    """Stripe contrast over the noise at the mean stripe level, at the rod centre.

    ``(bright - dark) * full_well / sqrt(mean_e + read_e^2 + quantisation_e^2)``
    at the peak illumination (1/12 count^2 of quantisation noise).
    """
    contrast_e = (optics.bright_level - optics.dark_level) * optics.full_well_e
    mean_e = 0.5 * (optics.bright_level + optics.dark_level) * optics.full_well_e
    gain_e = optics.full_well_e / optics.full_scale
    variance = (mean_e if optics.shot_noise else 0.0) + optics.read_noise_e**2
    if optics.bit_depth is not None:
        variance += gain_e**2 / 12.0
    return float(contrast_e / np.sqrt(variance)) if variance > 0 else float("inf")
