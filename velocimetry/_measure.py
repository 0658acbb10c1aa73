"""Frames to per-frame pattern shifts (px) with errors, validity and quality."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from . import _phase, _template
from ._errors import NoStripes
from ._estimate import evenly
from ._estimate_phase import estimate_phase
from ._estimate_rodmap import FINE_MAP_VIEW_PX, along_the_rod, estimate_rodmap
from ._estimate_template import estimate_template
from ._parallel import background
from ._pitch import refine_pitch_px, stripe_pitch_px
from ._profiles import flatten
from ._source import FrameSource

QUICK_PITCH_FRAMES = 16  # setting quick_pitch: frames of the first pitch guess
_SNR_DEFINITION = "peak-to-peak stripe contrast / per-pixel noise sigma (single frame, before column averaging)"


@dataclass(frozen=True)
class Measurement:
    """Shifts toward larger rows relative to the first valid frame."""

    shift_px: np.ndarray  # NaN where invalid
    shift_err_px: np.ndarray  # independent per-frame 1-sigma (NaN where invalid)
    valid: np.ndarray
    pitch_px: float
    roi: tuple[int, int, int, int]
    harmonics: int
    reference_index: int
    quality: dict = field(default_factory=dict)
    scale_rel_err: float = float("nan")  # 1-sigma relative error of pitch_px
    origin_err_px: float = 0.0  # 1-sigma error of the common origin (shift 0)
    t_s: np.ndarray | None = None  # the frames' times (a stream's are known only once read)
    white_err_px: np.ndarray | None = None  # the part of shift_err_px independent from frame to frame
    slow_parts: tuple = ()  # ((variance px^2, correlation length along the rod px), ...): see _slow_parts
    print_err_px: np.ndarray | None = None  # each frame's error from the print the map misses, relative
    # to the origin's (see measure; not in shift_err_px: common to frames whose views overlap)
    offset_err_px: np.ndarray | None = None  # each frame's offset from the first frames by the warp
    # correction's walk in a long view (see walk_offset_err; not in shift_err_px: slow, and kept out
    # of the outliers' and the origin's weights)


def _pixel_noise(source, roi, picks=None) -> float:
    """Per-pixel noise sigma from differences of neighbouring rod columns.

    Stripes run across the rod, so neighbouring columns see the same profile
    up to a gain and offset (uneven light); what the profile does not
    explain in their difference is pixel noise (times sqrt 2). Print
    irregularities, common to all columns, do not count as noise.
    """
    r0, r1, c0, c1 = roi
    if c1 - c0 < 2:
        return float("nan")
    # (m, ncols, rows) float64, rows contiguous
    frames = source.head() if picks is None else source.take(picks)
    block = np.ascontiguousarray(frames[:, r0:r1, c0:c1].transpose(0, 2, 1), dtype=float)
    profile = block.mean(axis=1)
    d = np.diff(block, axis=1)  # (m, ncols-1, rows)
    p = profile - profile.mean(axis=1, keepdims=True)
    d -= d.mean(axis=2, keepdims=True)
    pp = np.maximum(np.einsum("mr,mr->m", p, p), 1e-300)
    slope = np.einsum("mr,mcr->mc", p, d) / pp[:, None]
    # the residual of d after its projection on p: sum d^2 - slope^2 sum p^2
    resid2 = float(np.einsum("mcr,mcr->", d, d) - np.sum(slope**2 * pp[:, None]))
    dof = max(d.shape[2] - 2, 1)
    return float(np.sqrt(max(resid2, 0.0) / (d.shape[0] * d.shape[1] * dof) / 2.0))


def resolvable_harmonics(length: int, pitch_px: float) -> int:
    """Harmonics a single profile's sampling of the period pins down.

    With a (near) integer pitch the rows sample only a few phases of the
    period, and a template with more harmonics could absorb any
    one-pixel-periodic warp of the positions (peak locking); the template is
    then kept below the sampling's phase resolution.
    """
    phases = np.sort(np.mod(np.arange(length), pitch_px) / pitch_px)
    gap = max(float(np.max(np.diff(phases))), 1.0 - phases[-1] + phases[0])
    return max(1, int(np.ceil(0.5 / gap)) - 1)


def _spikes(shift_px, t_s, err_px, threshold, floor_px) -> np.ndarray:
    """Isolated spikes: a sample far from the line through its neighbours."""
    n = shift_px.size
    flag = np.zeros(n, dtype=bool)
    if n < 3:
        return flag
    t0, t1, t2 = t_s[:-2], t_s[1:-1], t_s[2:]
    frac = (t1 - t0) / (t2 - t0)
    interp = shift_px[:-2] + frac * (shift_px[2:] - shift_px[:-2])
    sigma = np.sqrt(err_px[1:-1] ** 2 + ((1 - frac) * err_px[:-2]) ** 2 + (frac * err_px[2:]) ** 2)
    sigma = np.maximum(sigma, floor_px)
    with np.errstate(invalid="ignore", divide="ignore"):
        score = np.abs(shift_px[1:-1] - interp) / sigma
    score = np.nan_to_num(score, nan=0.0)
    full = np.concatenate([[0.0], score, [0.0]])
    peak = (full >= np.roll(full, 1)) & (full >= np.roll(full, -1))
    flag = peak & (full > threshold)
    return flag


_ALIAS_RISK_PITCH = 0.3  # "any": initial shift per frame (pitch) that warns of aliasing


def _motion_checks(shift_px, err_px, t_s, valid, pitch, settings) -> dict:
    """Per-frame speed in pitches and the steps against the declared direction.

    Returns JSON-safe quality entries: initial_step_pitch (mean shift per
    frame interval over the first ``predictor_lag`` steps), max_step_pitch,
    aliasing_risk ("any" only: the initial shift exceeds _ALIAS_RISK_PITCH,
    so the same frames fit a motion of shift - pitch per frame as well) and
    direction_violations (+ indices: the later frame of each step that goes
    against "down"/"up" by more than outlier_sigma x its error, at least
    outlier_floor_px).
    """
    index = np.flatnonzero(valid)
    out = {"initial_step_pitch": 0.0, "max_step_pitch": 0.0, "aliasing_risk": False,
           "direction_violations": 0, "direction_violation_indices": []}
    if index.size < 2:
        return out
    step = np.diff(shift_px[index])
    dt = np.diff(t_s[index])
    per_frame = step * (np.median(dt) / dt) / pitch
    lag = settings["predictor_lag"]
    out["initial_step_pitch"] = float(np.mean(per_frame[:lag]))
    out["max_step_pitch"] = float(np.max(np.abs(per_frame)))
    direction = settings["direction"]
    if direction == "any":
        out["aliasing_risk"] = bool(abs(out["initial_step_pitch"]) > _ALIAS_RISK_PITCH)
        return out
    sign = 1.0 if direction == "down" else -1.0
    limit = np.maximum(settings["outlier_sigma"] * np.hypot(err_px[index][1:], err_px[index][:-1]),
                       settings["outlier_floor_px"])
    against = index[1:][sign * step < -limit]
    out["direction_violations"] = int(against.size)
    out["direction_violation_indices"] = [int(i) for i in against[:100]]
    return out


def _phasors(profiles: np.ndarray, pitch: float, flat: bool, *, near=False):
    """The fundamental's phasor of every profile, whether it was measurable, and each profile's
    mean (chunked: no full-size temporaries; one product per chunk gives phasor and mean).

    ``near`` (not ``flat``): also the sums that give the phasors at a nearby pitch without
    reading the profiles again (see ``_phasors_near``), as a fourth result.
    """
    n, length = profiles.shape
    phasors = np.empty(n, dtype=complex)
    means = np.empty(n)
    ok = np.ones(n, dtype=bool)
    window = np.hanning(length)
    leak = _phase.fundamental(np.ones((1, length)), pitch, window)[0]  # a constant's phasor
    x = np.arange(length) - (length - 1) / 2.0
    theta = 2.0 * np.pi * x / pitch
    columns = [window * np.cos(theta), window * np.sin(theta), np.full(length, 1.0 / length)]
    near = near and not flat
    if near:  # the window's cosine and sine times x and x^2: the phasor's first two frequency derivatives
        columns += [x * columns[0], x * columns[1], x * x * columns[0], x * x * columns[1]]
        moments = np.empty((n, 4))
    basis = np.stack(columns, axis=1)
    for first in range(0, n, 4096):
        block = profiles[first : first + 4096]
        sl = slice(first, first + block.shape[0])
        if flat:
            data, ok[sl] = flatten(np.asarray(block, dtype=float), pitch)
            phasors[sl] = _phase.fundamental(data, pitch, window)
            means[sl] = np.asarray(block, dtype=float).mean(axis=1)
        else:  # the phasor of (profile - its mean), without the copy
            parts = block @ basis.astype(block.dtype, copy=False)
            means[sl] = parts[:, 2]
            phasors[sl] = (parts[:, 0] - 1j * parts[:, 1]) - parts[:, 2] * leak
            if near:
                moments[sl] = parts[:, 3:]
    if near:
        return phasors, ok, means, (pitch, phasors + means * leak, moments)
    return phasors, ok, means


NEAR_PHASE = 0.05  # rad: the largest phase change across the half window that _phasors_near takes


def _phasors_near(sums, means, pitch: float, length: int):
    """The phasors at ``pitch`` from ``_phasors(..., near=True)``'s sums at a nearby pitch (second-order
    Taylor in the frequency: with the phase change across the half window dw L / 2 <= NEAR_PHASE,
    the neglected third-order term is below 2e-5 rad), or None when the pitch is not near enough."""
    old_pitch, raw, moments = sums
    dw = 2.0 * np.pi * (1.0 / pitch - 1.0 / old_pitch)
    if abs(dw) * length / 2.0 > NEAR_PHASE:
        return None
    xc, xs, x2c, x2s = moments.T
    # sum w cos(w' x) P = C - dw XS - dw^2 X2C / 2; sum w sin(w' x) P = S + dw XC - dw^2 X2S / 2
    c = raw.real - dw * xs - 0.5 * dw * dw * x2c
    s = -raw.imag + dw * xc - 0.5 * dw * dw * x2s
    leak = _phase.fundamental(np.ones((1, length)), pitch, np.hanning(length))[0]
    return (c - 1j * s) - means * leak


def measure(source: FrameSource, t_s, roi, settings: dict, progress=None, *, fine_map_view_px=0) -> Measurement:
    """Run the displacement pipeline with resolved ``settings`` (see PRESETS).

    ``t_s`` is the times array, or a callable giving it from the frame count
    (a stream's length is known only once read). ``progress`` (callable of
    a fraction 0-1) is called as the work advances. ``fine_map_view_px``: see
    ``estimate_rodmap``.
    """
    notes: list[str] = []
    roi = source.find_roi(roi, settings["rod_threshold"])
    ncols = roi[3] - roi[2]
    profiles = source.profiles(roi, progress, share=0.3)  # (on both cores)
    # the pixel noise of the first frames (see below: the print's error part, stated only without a
    # warp correction) needs only them: on the second core meanwhile (frames in memory only: an
    # array-like's reads stay on this thread, one at a time; a stream's first frames: once read)
    in_memory = isinstance(source.frames, np.ndarray)
    states_print = settings["estimator"] == "rodmap" and settings["map_iterations"] == 0
    head_noise = background(_pixel_noise, source, roi) if in_memory and states_print else None
    n, length = profiles.shape
    if callable(t_s):
        t_s = t_s(n)
    quick_pitch = settings["quick_pitch"] and settings["estimator"] == "rodmap"  # (a second estimate follows)
    if settings["pitch_px"] is not None:
        pitch = float(settings["pitch_px"])
    else:
        # quick_pitch: a first guess from fewer frames (it only places the frames of the second)
        picks = evenly(np.arange(n), QUICK_PITCH_FRAMES if quick_pitch else settings["pitch_frames"])
        pitch = stripe_pitch_px(np.asarray(profiles[picks], dtype=float))

    saturated = np.zeros(n, dtype=bool)
    if source.dtype.kind in "ui":
        top = np.iinfo(source.dtype).max
        for first in range(0, n, 4096):
            block = profiles[first : first + 4096]
            saturated[first : first + block.shape[0]] = np.count_nonzero(block >= top, axis=1) > 0.5 * length
    if quick_pitch and settings["pitch_px"] is None:  # (the pitch changes a little below: see _phasors_near)
        phasors, ok, means, sums = _phasors(profiles, pitch, settings["flatten"], near=True)
    else:
        (phasors, ok, means), sums = _phasors(profiles, pitch, settings["flatten"]), None
    data = None
    if settings["estimator"] == "phase":
        data = np.asarray(profiles, dtype=float) - np.asarray(profiles, dtype=float).mean(axis=1, keepdims=True)
        if settings["flatten"]:
            data = flatten(np.asarray(profiles, dtype=float), pitch)[0]
    amplitude = np.abs(phasors)
    reference_amp = np.median(amplitude[ok]) if ok.any() else 0.0
    blank = ~ok | (amplitude < settings["blank_fraction"] * reference_amp) | saturated
    valid = ~blank
    if valid.sum() < 2:
        raise NoStripes(f"`frames`: only {int(valid.sum())} frame(s) show the stripes; need 2")
    if blank.any():
        notes.append(f"{int(blank.sum())} blank, saturated or stripe-less frame(s) marked invalid")
    if progress is not None:
        progress(0.35)

    def first_pass(phasors, pitch):
        return _phase.unwrap_by_prediction(
            _phase.wrapped_shift_px(phasors, pitch), t_s, valid, pitch, lag=settings["predictor_lag"],
            direction=settings["direction"], margin=settings["direction_margin"],
        )

    shift = first_pass(phasors, pitch)
    if settings["pitch_px"] is None and settings["estimator"] == "rodmap":
        # the pitch again from frames spread along the rod's travel: frames spread in time are
        # mostly a rest on a long recording that ends at rest, one stretch of the print whose
        # irregularities bias the period (a 20,000-frame 85 cm drop, 89 % at rest: a first pass
        # warped by 230 mpx over its travel, of which ~2 mpx survived the warp corrections)
        moving = np.flatnonzero(valid)
        picks = moving[along_the_rod(shift[moving], settings["pitch_frames"], pitch)]
        if quick_pitch:  # refined near the first guess, without a periodogram
            again = refine_pitch_px(np.asarray(profiles[picks], dtype=float), pitch)
        else:
            again = stripe_pitch_px(np.asarray(profiles[picks], dtype=float))
        if abs(again / pitch - 1.0) > 1e-7:
            pitch = again
            phasors = None if sums is None else _phasors_near(sums, means, pitch, length)
            if phasors is None:
                phasors, _, _ = _phasors(profiles, pitch, settings["flatten"])
            shift = first_pass(phasors, pitch)

    harmonics = min(int(np.floor(settings["harmonic_cutoff"] * pitch)), resolvable_harmonics(length, pitch))
    harmonics = max(1, harmonics)
    wanted = max(1, int(np.floor(settings["harmonic_cutoff"] * pitch)))
    square = harmonics < wanted
    weights = _template.tukey(length, 0.0 if settings["taper_px"] is None else settings["taper_px"])
    index = np.flatnonzero(valid)
    estimator = settings["estimator"]
    if square and estimator != "phase":
        notes.append(
            f"pitch {pitch:.4f} px samples few phases of the period (near-integer or simple-fraction "
            "pitch): a learned template would be degenerate (peak locking), so a printed-square-wave "
            "template (duty, soft edges) was fitted"
        )
    args = (profiles, index, shift, weights, pitch, harmonics, square, settings)
    if estimator == "phase":
        result = estimate_phase(*args, data=data, amplitude=amplitude, reference_amp=reference_amp)
    elif estimator == "template":
        result = estimate_template(*args)
    else:
        result = estimate_rodmap(*args, t_s=t_s[index], means=means[index],
                                 progress=None if progress is None else (lambda f: progress(0.35 + 0.6 * f)),
                                 fine_map_view_px=fine_map_view_px)
    notes.extend(result.notes)
    pitch = result.pitch_px
    shift[index] = result.shift_px
    err = np.full(n, np.nan)
    err[index] = result.shift_err_px
    unmeasured = index[~np.isfinite(result.shift_err_px)]
    if unmeasured.size:  # rows that no learned map saw (a rod racing through a short view)
        valid[unmeasured] = False
        notes.append(f"{unmeasured.size} frame(s) whose view no learned map saw marked invalid")
    estimator = result.estimator
    raw_err = err.copy()  # the registration's error, its residual taken as white noise
    calibration = 1.0
    if estimator == "rodmap" and settings["calibrate_errors"]:
        calibration = float(np.clip(calibrate_errors(shift[index], err[index], t_s[index]), 0.5, 4.0))
        err[index] *= calibration
    white_err = err.copy()
    map_err = np.zeros(n)
    if result.map_err_px is not None:
        map_err[index] = calibration * result.map_err_px
    # The last warp correction's noise (``result.walk_err_px``: the frames' stretch noise taken as
    # independent and integrated along the rod from the first frame) goes into the per-frame error
    # (which sets the outliers and the origin's weights) only in views shorter than
    # FINE_MAP_VIEW_PX rows: in a short view (the demo's 64 rows, 1 knot/px) the map holds a slow
    # warp that no residual shows, and without the walk bench_fitting's pulls through camera ->
    # PIV -> fit widen from 1.00 / 1.00 / 0.92 (v0, k, d1) to 1.23 / 1.59 / 1.27.
    walk_err = np.zeros(n)
    if result.walk_err_px is not None and length < FINE_MAP_VIEW_PX:
        walk_err[index] = calibration * result.walk_err_px
    # in a long view beside it (z_err and the error model only, so the positions, outliers and
    # origin are unchanged): an offset of the later frames from the first ones, see walk_offset_err
    offset_err = walk_offset_err(result.walk_err_px, index, n, calibration, length)
    lock_err = np.zeros(n)
    if result.slow_err_px is not None:
        lock_err[index] = result.slow_err_px
    frames_used = index[result.frames_used]
    picks = evenly(frames_used, 16)
    sigma_pixel_job = background(_pixel_noise, source, roi, picks, here=not in_memory)  # needed last
    print_var = 0.0
    if estimator.startswith("rodmap") and states_print:
        # without a warp correction the print the map misses stays in the shifts (print_error_var;
        # with one it is removed, and what the correction leaves is its walk)
        # the pixel noise of the first frames: the same frames whatever the source's chunking
        # (the learning frames of a stream are not all at hand), so the errors are identical
        # (a stream's first frames are complete only once read)
        head_noise = _pixel_noise(source, roi) if head_noise is None else head_noise.result()
        if np.isfinite(head_noise) and head_noise > 0:
            print_var = print_error_var(raw_err[index], result.noise, head_noise**2 / ncols)
    err[index] = np.hypot(np.hypot(np.hypot(err[index], walk_err[index]), lock_err[index]), map_err[index])

    # isolated spikes (glitches, gross errors) become invalid
    index = np.flatnonzero(valid)
    spikes = _spikes(shift[index], t_s[index], err[index], settings["outlier_sigma"], settings["outlier_floor_px"])
    outliers = index[spikes]
    if outliers.size:
        valid[outliers] = False
        notes.append(f"{outliers.size} outlier frame(s) marked invalid")
    shift[~valid] = np.nan
    err[~valid] = np.nan
    white_err[~valid] = np.nan
    reference = int(np.flatnonzero(valid)[0])
    origin, origin_err = _origin(shift, err, t_s, valid, settings)
    # the first frames see the same part of the map: its noise is common to them, not averaged
    first = np.flatnonzero(valid)[: settings["sg_window"]]
    origin_err = float(np.hypot(origin_err, np.mean(map_err[first])))
    shift = shift - origin
    offset_err[~valid] = np.nan  # (the walk of a long view: see walk_offset_err)
    slow_parts = _slow_parts(shift, valid, length, print_var, map_err, np.hypot(walk_err, offset_err), lock_err,
                             origin_err)
    # the print the map misses, as the error model states it (variance print_var, an exponential of
    # length view_length in the rod's position), relative to the first frames that set the origin:
    # frames that still see their part of the rod share its error with the origin (a rest: none),
    # frames far from it carry their own (the origin's own share is averaged over the views its
    # window spans, and not added)
    with np.errstate(invalid="ignore"):
        print_err = np.sqrt(print_var * -np.expm1(-np.abs(shift) / view_length(length)))

    motion = _motion_checks(shift, err, t_s, valid, pitch, settings)
    if motion["aliasing_risk"]:
        notes.append(
            f"aliasing risk: the rod starts at {motion['initial_step_pitch']:+.2f} pitch per frame with "
            "direction='any'; a motion one pitch per frame faster in the other direction fits the "
            "frames equally well; declare direction='down' or 'up'"
        )
    if motion["direction_violations"]:
        notes.append(
            f"{motion['direction_violations']} step(s) against direction={settings['direction']!r} "
            f"beyond the noise (frames {motion['direction_violation_indices'][:10]})"
        )
    sigma_pixel = sigma_pixel_job.result()
    if not np.isfinite(sigma_pixel) or sigma_pixel <= 0:
        sigma_pixel = float(np.median(result.noise)) * np.sqrt(ncols)
    snr_frames = result.contrast / sigma_pixel
    snr = float(np.median(snr_frames)) if np.size(snr_frames) else float("nan")
    low_snr = not snr >= settings["low_snr"]
    if low_snr:
        notes.append(f"very low SNR: estimated {snr:.2f} (< {settings['low_snr']})")
    for note in notes:
        warnings.warn(note, RuntimeWarning, stacklevel=3)
    quality = {
        "snr": snr,
        "snr_definition": _SNR_DEFINITION,
        "low_snr": bool(low_snr),
        "position_noise_px": float(np.nanmedian(err)),
        "pixel_noise": float(sigma_pixel),
        "pitch_px": pitch,
        "n_frames": int(n),
        "n_valid": int(valid.sum()),
        "blank_frames": int(blank.sum()),
        "saturated_frames": int(saturated.sum()),
        "outliers": int(outliers.size),
        "outlier_indices": [int(i) for i in outliers[:100]],
        "invalid_indices": [int(i) for i in np.flatnonzero(~valid)[:100]],
        "reference_index": reference,
        "estimator": estimator,
        "direction": settings["direction"],
        **motion,
        "warnings": notes,
    }
    quality["scale_rel_err"] = result.scale_rel_err
    quality["error_calibration"] = calibration
    if result.map_knots_per_px is not None:
        quality["map_knots_per_px"] = result.map_knots_per_px
    if progress is not None:
        progress(0.95)
    return Measurement(shift, err, valid, pitch, tuple(int(v) for v in roi), harmonics, reference, quality,
                       scale_rel_err=float(result.scale_rel_err), origin_err_px=origin_err, t_s=t_s,
                       white_err_px=white_err, slow_parts=slow_parts, print_err_px=print_err,
                       offset_err_px=offset_err)


def _origin(shift_px, err_px, t_s, valid, settings, *, longest=401, extra_orders=2):
    """The first valid frame's position from a polynomial over its neighbours.

    Displacements are measured from it, so its error is common to every
    frame. Candidate fits: degree ``sg_order`` to ``sg_order + extra_orders``
    over the first valid frames, windows from ``longest`` down to
    ``sg_window`` (in steps of 0.8x); a fit is consistent when its
    chi-square is within three standard deviations of its degrees of
    freedom (no impact or release inside that the polynomial misses).
    Among the consistent fits the one with the smallest error at the first
    frame is taken (a quadratic's error there is ~3/sqrt(window) of one
    frame's; a longer window with one more degree usually beats a short
    one). With no consistent fit, the fit whose error scaled by the root of
    its reduced chi-square is smallest; with too few frames for any fit, the
    first frame's own position.
    """
    index = np.flatnonzero(valid)
    order = settings["sg_order"]
    if index.size < order + 2:
        return float(shift_px[index[0]]), float(err_px[index[0]])
    windows = []
    window = min(longest, index.size)
    while True:
        windows.append(window)
        if window <= settings["sg_window"]:
            break
        window = max(settings["sg_window"], int(window * 0.8))
    best = None
    fallback = None
    head = index[: windows[0]]
    t = t_s[head] - t_s[head[0]]
    w = 1.0 / np.maximum(err_px[head], 1e-12)
    y = shift_px[head] * w
    top = order + extra_orders
    for window in windows:
        tau = t[:window] / max(float(t[window - 1]), 1e-300)
        vander = np.vander(tau, top + 1, increasing=True) * w[:window, None]
        for degree in range(order, top + 1):
            dof = window - degree - 1
            if dof < 4:
                continue
            basis = vander[:, : degree + 1]
            normal = basis.T @ basis
            try:
                cov = np.linalg.inv(normal)
            except np.linalg.LinAlgError:
                continue
            coef = cov @ (basis.T @ y[:window])
            chi2 = float(np.sum((basis @ coef - y[:window]) ** 2)) / dof
            error = float(np.sqrt(max(cov[0, 0], 0.0)))
            if chi2 < 1.0 + 3.0 * np.sqrt(2.0 / dof):
                if best is None or error < best[1]:
                    best = (float(coef[0]), error)
            else:
                scaled = error * np.sqrt(chi2)
                if fallback is None or scaled < fallback[1]:
                    fallback = (float(coef[0]), scaled)
    if best is None and fallback is None:  # too few frames for any candidate's 4 dof
        return float(shift_px[index[0]]), float(err_px[index[0]])
    return best if best is not None else fallback


def calibrate_errors(shift_px, err_px, t_s):
    """Factor that makes per-frame errors match the track's own white noise.

    Third differences of a smooth track are noise (motion contributes
    ``jerk * dt^3``, negligible); divided by the error they predict from the
    frames' errors, their robust spread (1.4826 MAD) is the factor by which
    the errors are off. Four samples across a gap in the times (a dropped
    frame) take the third divided difference on their times instead, which
    a quadratic motion also leaves at 0: the plain difference there is
    ``~velocity x gap``, an outlier that shifts the median (3 % dropped
    frames put ~9 % of the windows across a gap; their share raised the
    factor ~10 %, so the dropped-frames scenes stated ~10 % too much white
    error and 0.73-0.75 of the frames fell within +-1 z_err). Returns 1.0
    for fewer than 16 frames.
    """
    if shift_px.size < 16:
        return 1.0
    d3 = shift_px[3:] - 3 * shift_px[2:-1] + 3 * shift_px[1:-2] - shift_px[:-3]
    e2 = err_px**2
    predicted = np.sqrt(e2[3:] + 9 * e2[2:-1] + 9 * e2[1:-2] + e2[:-3])
    t = np.asarray(t_s, dtype=float)
    dt = np.diff(t)
    step = float(np.median(dt))
    uneven = np.abs(dt - step) > 1e-6 * abs(step)
    across = np.flatnonzero(uneven[2:] | uneven[1:-1] | uneven[:-2])  # windows across a gap
    if across.size and step > 0:
        tau = (t - t[0]) / step
        window = across[:, None] + np.arange(4)[None, :]
        gaps = tau[window][:, :, None] - tau[window][:, None, :]  # tau_k - tau_j
        gaps[:, np.arange(4), np.arange(4)] = 1.0
        # the third divided difference's weights 1 / prod_{j != k} (tau_k - tau_j), times -6
        # (-> 1, -3, 3, -1 on even times, the plain difference's)
        weights = -6.0 / np.prod(gaps, axis=2)
        d3[across] = np.sum(weights * shift_px[window], axis=1)
        predicted[across] = np.sqrt(np.sum(weights**2 * e2[window], axis=1))
    z = d3 / predicted
    z = z[np.isfinite(z)]
    if z.size < 12:
        return 1.0
    return float(1.4826 * np.median(np.abs(z - np.median(z))))


def print_error_var(raw_err_px, noise, floor):
    """Variance (px^2) of the frames' error from the part of the print the map does not hold.

    A frame is registered to the learned map; what the map misses of the
    printed profile (edge errors finer than its knots) is fixed on the rod,
    so the frames that see a part of the rod share its effect on their
    shifts, and the track's third differences (``calibrate_errors``) do not
    see it. It is in the registration's residual, beside the pixel noise:
    the residual variance of each frame ``noise**2`` less the pixel noise of
    a column-averaged profile (``floor``: the per-pixel variance from
    neighbouring columns, which share the print, over the columns
    averaged) is the print's share, and the registration's error with the
    residual taken as white (``raw_err_px``) scaled by that share is its
    error. Returns the mean over the frames (the print's irregularity is
    the same along the rod).

    ``measure`` states it only without a warp correction (setting
    ``map_iterations`` 0). The map learns the print at the frames'
    positions, so a frame's print error is also a warp of the map: at
    wavelengths below one view the frames see the map differently and it
    learns the print, at one view and longer the frames' stretch shows it
    and the warp correction removes it (bins of at most a quarter of the
    view, ``_estimate_rodmap.warp_bin``); what is left is the correction's
    own noise (its walk). Measured on the demo's 27 drops of seed 0
    (64x16 px, 20 kHz, 0.12 px edge jitter; half variograms of the errors
    against the truth, mean over the drops): with 64 px bins the errors of
    positions 64 px apart differed by 22 mpx^2 (white 2.7, this variance
    stated 5.9 over an exponential of 32 px, which gave no dip after two
    views where the actual fell to 10); with the view's bins by 3.5, the
    white error, the walk and the map's noise stating 3.5 (32 px: 2.7
    against 3.2). On the realistic scenes (512 rows) it is 0.2-1.3 mpx,
    below a tenth of the white error in variance.
    """
    raw = np.asarray(raw_err_px, dtype=float)
    noise2 = np.asarray(noise, dtype=float) ** 2
    ok = np.isfinite(raw) & np.isfinite(noise2) & (noise2 > 0)
    if not ok.any():
        return 0.0
    share = np.clip(1.0 - floor / noise2[ok], 0.0, 1.0)
    return float(np.mean(raw[ok] ** 2 * share))


def walk_offset_err(walk_err_px, index, n, calibration, length) -> np.ndarray:
    """Each frame's 1-sigma offset (px) from the first frames by the last warp correction's walk
    in a view of at least ``FINE_MAP_VIEW_PX`` rows (zeros in a shorter view, where the walk is in
    the per-frame error, and without a warp correction).

    The correction integrates the frames' stretch along the rod from the first frame, so its noise
    (the bins' stretch means, ``walk_err_px``, times the error ``calibration``) moves every later
    frame by one draw that grows with the distance travelled, and a rest at the end of a fall
    holds it for all its frames (hundreds). It is stated whole: no constant is fitted to it.

    Measured (``benchmarks/bench_velocimetry.py`` scenes, every preset; the square-template tracks
    of pp-20cm at seed 102 left out, their white error is uncalibrated):

    - the stage: without the last warp correction the last 400 of 2,000 frames sit 0.2-13 mpx^2
      (mean square over seeds 1-6, balanced; fast up to 735) off the first 100; with it
      0.03-10 mpx^2, the walk's size: over seeds 100-105 (the calibration seeds; 1-6 are the
      benchmark's) that mean square offset, less its other stated parts, is 0.93x the walk's
      variance (pooled; fall 0.7-1.1x, SNR 0.8-1.0x);
    - noise-driven: the same print rendered again with other pixel noise (8 replicates each of
      steel-20cm-snr5 seed 2, steel-40cm seed 2, steel-40cm-snr6 seed 1) moves that offset by
      0.57-1.05 / 0.48-0.74 / 0.62-0.85x the walk's variance (over the presets);
    - against the truth: the last frames' mean error, squared and pooled over seeds and scenes,
      over what z_err states for it, was 1.33 (seeds 100-105) and 1.63 (1-6) at 2,000 frames
      (the last 400, deep in the rest) without the walk, 0.56 and 0.68 with it; at 1,200 frames
      (steel-40cm and steel-85cm, seeds 300-311, the last 200, at the stop) 3.57 without, 1.28
      with it (tests/velocimetry/test_walk_offset.py). A share of the walk fitted to the
      2,000-frame figure (0.24 on seeds 100-105) would leave the 1,200-frame one at 2.5, so none
      is. Why a long rest holds less than the walk is not known: not the origin, which is fitted
      over the first (up to 401) frames, where a fall's walk builds up 51-77 % of its variance;
      the walk taken relative to the origin's own estimate (its polynomial's weights on those
      frames, the walk's covariance the smaller variance) left every figure on seeds 101-102 the
      same to two decimals. Pooled over the 2,000-frame scenes of seeds 1-6 the RMS ratio went from
      1.02-1.08 to 0.93-0.98 (falls and SNR), the fraction within +-1 z_err from 0.64-0.67 to
      0.69-0.72.
    """
    out = np.zeros(n)
    if walk_err_px is not None and length >= FINE_MAP_VIEW_PX:
        out[index] = calibration * np.asarray(walk_err_px, dtype=float)
    return out


def view_length(length) -> float:
    """Correlation length (px along the rod) of an error a frame sees through its view of ``length``
    rows: two frames share the overlap of their views, a triangle of half-width ``length`` in the
    distance between them, whose integral an exponential of length ``length / 2`` matches."""
    return max(float(length) / 2.0, 1.0)


LOCK_TRAVEL_PX = 64.0  # peak_locking's step_travel_px: the locking changes as the rod travels this far


def _slow_parts(shift_px, valid, length, print_var, map_err, walk_err, lock_err, origin_err):
    """The slow errors as ((variance px^2, correlation length along the rod px), ...).

    Each is stated as a stationary exponential in the rod's position (the
    form of ``ErrorModel``): ``var * exp(-|d_i - d_j| / length)``.

    - the print the map misses (``print_error_var``, only without a warp
      correction) and the map's own
      noise: each frame sees them through its view of ``length`` rows, so
      two frames share the part of their views that overlaps (a triangle
      of half-width ``length`` in the distance moved; the exponential of
      equal integral has length ``length / 2``);
    - the warp correction's uncertainty, a random walk along the rod from
      the first frame (variance ``rate * distance``; in a view of at least
      ``FINE_MAP_VIEW_PX`` rows stated beside the per-frame error, see
      ``walk_offset_err``): an exponential whose
      variance of differences grows at that rate for distances below the
      travel (``var = rate * travel``, ``length = 2 * travel``);
    - the peak locking the motion did not identify (its coefficients walk
      with the travel over ``LOCK_TRAVEL_PX``);
    - the origin's error, common to every frame.
    """
    index = np.flatnonzero(valid)
    if index.size == 0:
        return ()
    d = shift_px[index]
    travel = float(np.max(d) - np.min(d))
    parts = []
    view = view_length(length)
    local = float(print_var + np.mean(map_err[index] ** 2))
    if local > 0:
        parts.append((local, view))
    walk2 = walk_err[index] ** 2
    distance = np.abs(d - d[0])
    if travel > 0 and np.max(walk2) > 0:
        far = distance > 0.5 * np.max(distance)
        rate = float(np.mean(walk2[far] / distance[far]))
        parts.append((rate * travel, 2.0 * travel))
    lock2 = float(np.mean(lock_err[index] ** 2))
    if lock2 > 0:
        parts.append((lock2, LOCK_TRAVEL_PX))
    if origin_err > 0:
        parts.append((float(origin_err) ** 2, 1e3 * max(travel, float(length))))
    return tuple(parts)
