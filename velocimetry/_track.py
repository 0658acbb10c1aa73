"""``track``: frames of the striped rod to z(t), v(t), a(t) with errors."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import check_calibration, check_roi, check_times
from ._derivatives import local_polynomial
from ._estimate_rodmap import FINE_MAP_VIEW_PX
from ._measure import measure
from ._parallel import one_blas_thread
from ._presets import resolve_settings
from ._source import CHUNK_FRAMES, FrameSource


@dataclass(frozen=True, eq=False)
class ErrorModel:
    """The covariance of a track's position errors as the estimator states it (cm).

    ``Sigma_ij = white_err_cm_i^2 [i == j] + sum_k corr_var_cm2[k] exp(-|z_i - z_j| / corr_length_cm[k])``

    over the track's samples, with ``z`` the track's positions: a white part
    per frame plus parts that follow the rod's position (a frame's slow error
    is set by the part of the printed rod in view, so frames that see the same
    part share it, at rest for every frame). ``fitting`` uses it for the
    contact's error and the fits' covariances (``api.pipeline`` turns it into
    a ``fitting.TrackNoise``).

    Attributes
    ----------
    white_err_cm : (n,) ndarray of float, cm
        Independent per-frame 1-sigma error (NaN where the frame is not valid).
    corr_var_cm2 : tuple of float, cm^2
    corr_length_cm : tuple of float, cm
        Variance and correlation length along the rod of each slow part.
    """

    white_err_cm: np.ndarray
    corr_var_cm2: tuple = ()
    corr_length_cm: tuple = ()

    def __post_init__(self):
        white = np.asarray(self.white_err_cm, dtype=float)
        if white.ndim != 1:
            raise ValueError(f"`white_err_cm` must be 1-d, got shape {white.shape}")
        if np.any(white[np.isfinite(white)] < 0) or np.any(np.isinf(white)):
            raise ValueError("`white_err_cm` must be >= 0 and finite (NaN where not valid)")
        variances = tuple(float(v) for v in self.corr_var_cm2)
        lengths = tuple(float(v) for v in self.corr_length_cm)
        if len(variances) != len(lengths):
            raise ValueError(f"`corr_var_cm2` and `corr_length_cm` must have equal lengths, got "
                             f"{len(variances)} and {len(lengths)}")
        if not all(math.isfinite(v) and v >= 0 for v in variances):
            raise ValueError(f"`corr_var_cm2` must be finite and >= 0, got {variances}")
        if not all(math.isfinite(v) and v > 0 for v in lengths):
            raise ValueError(f"`corr_length_cm` must be finite and > 0, got {lengths}")
        object.__setattr__(self, "white_err_cm", white)
        object.__setattr__(self, "corr_var_cm2", variances)
        object.__setattr__(self, "corr_length_cm", lengths)

    def to_dict(self) -> dict:
        """JSON-safe dict (NaN as None)."""
        return {"white_err_cm": [None if not math.isfinite(v) else v for v in self.white_err_cm.tolist()],
                "corr_var_cm2": list(self.corr_var_cm2), "corr_length_cm": list(self.corr_length_cm)}


@dataclass(frozen=True)
class Track:
    """The rod's track, one sample per input frame (CGS units).

    Attributes
    ----------
    t_s : (n,) ndarray, s
        The input timestamps (or ``i * frame_interval_s``).
    z_cm : (n,) ndarray, cm
        Displacement, up positive, since the first valid frame (its position
        taken from a local polynomial over its ``sg_window`` neighbours, so
        ``z_cm`` there is that frame's noise, not exactly 0); NaN only where
        ``valid`` is False.
    v_cm_s, a_cm_s2 : (n,) ndarray, cm/s and cm/s^2
        Local-polynomial derivatives of z (settings ``sg_window``, ``sg_order``).
    z_err_cm, v_err_cm_s, a_err_cm_s2 : (n,) ndarray
        1-sigma errors propagated from the per-frame position noise; z_err
        also holds the slow errors common to neighbouring frames (the
        learned map's own noise, with ``map_iterations`` 0 the part of the
        print the map does not hold, relative to the first frames' view
        (with a warp correction, every preset, the correction removes it
        and its walk stands for what is left), the peak locking the
        motion did not identify, the warp correction's random walk along
        the rod from the first frame, an offset of the later frames from
        the first ones that a rest holds for all its frames: in views of
        512 rows or more beside ``shift_err``, see
        ``velocimetry._measure.walk_offset_err``)
        and the origin's error (the local polynomial's at the first valid
        frame). They do not include the
        scale error (see ``scale_rel_err``).
    valid : (n,) ndarray of bool
        Frames that were measured (not blank, saturated or outliers).
    quality : dict
        JSON-safe: snr (see snr_definition), position_noise_px, pitch_px,
        blank_frames, saturated_frames, outliers, dropped_frames, direction,
        initial_step_pitch, max_step_pitch (shift per frame in pitches),
        aliasing_risk, direction_violations (+ _indices), warnings...
    settings : dict
        JSON-safe: every setting used, with preset, roi, pitch_px, cm_per_px.
    cm_per_px : float
        The scale used.
    scale_rel_err : float
        1-sigma relative error of ``cm_per_px`` when it was derived from
        ``stripe_pitch_cm`` (``cm_per_px = stripe_pitch_cm / pitch_px``): the
        relative error of the measured pitch in px, from the stripes' phases
        along the whole rod map (the printing errors, independent from stripe
        to stripe, set it). It scales every displacement, velocity and
        acceleration by the same unknown factor ``1 + e``, ``e ~ N(0,
        scale_rel_err^2)``, fully correlated across samples, so it is not in
        the per-sample errors. 0.0 when ``cm_per_px`` was given (the caller
        owns that scale's error); NaN when it could not be estimated
        (estimators other than the rod map). The printed pitch itself
        (``stripe_pitch_cm``) is taken as exact.
    error_model : ErrorModel or None
        The covariance of the position errors with their correlation along
        the rod, when the estimator states it; None when it does not (then
        ``fitting`` fits a noise model to its own residuals). With
        ``track(state_error_model=True)`` (the default) the rod-map
        estimator states it: the white part is the registration's error
        calibrated on the track's third differences; the slow parts (see
        ``velocimetry._measure._slow_parts``) are the print the map does
        not hold (with ``map_iterations`` 0 only) and the map's own noise (shared by frames whose views
        overlap: length half the view), the warp correction's random walk,
        the unidentified peak locking and
        the origin's error (``z_err_cm`` holds the same parts).
    """

    t_s: np.ndarray
    z_cm: np.ndarray
    v_cm_s: np.ndarray
    a_cm_s2: np.ndarray
    z_err_cm: np.ndarray
    v_err_cm_s: np.ndarray
    a_err_cm_s2: np.ndarray
    valid: np.ndarray
    quality: dict
    settings: dict
    cm_per_px: float
    scale_rel_err: float = float("nan")
    error_model: ErrorModel | None = None

    def to_dict(self) -> dict:
        """JSON-safe dict: arrays as lists, NaN and inf as None."""

        def clean(values):
            return [None if not math.isfinite(v) else v for v in np.asarray(values, dtype=float).tolist()]

        out = {
            name: clean(getattr(self, name))
            for name in ("t_s", "z_cm", "v_cm_s", "a_cm_s2", "z_err_cm", "v_err_cm_s", "a_err_cm_s2")
        }
        out["valid"] = [bool(v) for v in self.valid]
        out["quality"] = _json_safe(self.quality)
        out["settings"] = _json_safe(self.settings)
        out["cm_per_px"] = float(self.cm_per_px)
        out["scale_rel_err"] = None if not math.isfinite(self.scale_rel_err) else float(self.scale_rel_err)
        out["error_model"] = None if self.error_model is None else self.error_model.to_dict()
        return out


def _json_safe(value):
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def _dropped_frames(t_s: np.ndarray) -> int:
    """Frames missing from the timestamps (gaps over 1.5 median intervals)."""
    if t_s.size < 3:
        return 0
    dt = np.diff(t_s)
    step = np.median(dt)
    gaps = dt > 1.5 * step
    return int(np.sum(np.rint(dt[gaps] / step) - 1))


def _prepare(frames, frame_interval_s, timestamps_s, roi, preset, overrides, chunk_frames=CHUNK_FRAMES):
    source = FrameSource(frames, chunk_frames=chunk_frames)
    if source.streamed:
        if (frame_interval_s is None) == (timestamps_s is None):
            check_times(2, frame_interval_s, timestamps_s)  # raises the usual message
        if frame_interval_s is not None:
            check_times(2, frame_interval_s, None)

        def t_s(n):
            return check_times(n, frame_interval_s, timestamps_s)
    else:
        t_s = check_times(source.n, frame_interval_s, timestamps_s)
    roi = None if roi is None else check_roi(roi, (source.rows, source.cols))
    settings = resolve_settings(preset, overrides)
    return source, t_s, roi, settings


def _check_progress(progress):
    if progress is not None and not callable(progress):
        raise TypeError(f"`progress` must be callable(fraction) or None, got {type(progress).__name__}")
    if progress is None:
        return None
    last = [0.0]

    def report(fraction):  # monotonic, in [0, 1]
        value = min(1.0, max(last[0], float(fraction)))
        last[0] = value
        progress(value)

    return report


def displacements_px(
    frames, *, frame_interval_s=None, timestamps_s=None, roi=None, preset="balanced", pairwise=False, **overrides
):
    """Pattern shift of every frame toward larger rows, in px, with its error.

    Each frame is measured against a fixed reference (the stripe template on
    the image grid), not by summing pairwise shifts, so errors do not
    accumulate; ``pairwise=True`` returns differences of consecutive frames
    of those same positions.

    Parameters
    ----------
    frames : (n, rows, cols) ndarray, integer or float
    frame_interval_s, timestamps_s : exactly one, s
        Times for the motion predictor that resolves the one-pitch ambiguity.
    roi, preset, **overrides
        As for :func:`track`.
    pairwise : bool
        Return the (n - 1,) consecutive differences instead.

    Returns
    -------
    shift_px, shift_err_px : ndarray, px
        Shift since the first valid frame (its position from a local
        polynomial over its neighbours; NaN where not measured) and its
        independent per-frame 1-sigma error (for ``pairwise``, the two
        frames' errors combined).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.arange(256)[None, :, None] - 0.3 * np.arange(5)[:, None, None]
    >>> frames = np.broadcast_to(100 + 60 * np.cos(2 * np.pi * x / 7.3), (5, 256, 4))
    >>> shift, err = displacements_px(frames, frame_interval_s=1e-5)
    >>> bool(np.allclose(shift, 0.3 * np.arange(5), atol=1e-3))  # the learned map is a regularised spline
    True
    """
    source, t_s, roi, settings = _prepare(frames, frame_interval_s, timestamps_s, roi, preset, overrides)
    with one_blas_thread():
        result = measure(source, t_s, roi, settings)
    shift, err = result.shift_px, result.shift_err_px
    if pairwise:
        return np.diff(shift), np.hypot(err[1:], err[:-1])
    return shift, err


def track(
    frames,
    *,
    frame_interval_s=None,
    timestamps_s=None,
    cm_per_px=None,
    stripe_pitch_cm=None,
    preset="balanced",
    roi=None,
    progress=None,
    chunk_frames=CHUNK_FRAMES,
    state_error_model=True,
    **overrides,
) -> Track:
    """Track the striped rod: z(t), v(t), a(t) with per-sample errors.

    The rod's columns are found (or ``roi`` used) and averaged into one
    profile per frame; the stripe pitch is estimated; a first pass (the
    stripes' fundamental phase) gives every frame's shift, with the
    one-pitch ambiguity resolved by a constant-velocity predictor on the
    timestamps, started in the declared ``direction`` (setting; default
    "down"); then the rod's own printed profile is learned in rod
    coordinates, apart from the camera-fixed light, and every frame is
    registered to it (every preset; they differ in how many frames teach
    the map and how many Gauss-Newton steps register; see
    ``velocimetry._estimate_rodmap``), the map's slow warp and the shifts'
    sub-pixel-phase error (peak locking) removed. v and a come
    from local polynomials (Savitzky-Golay on the true times), with errors
    propagated through the filter weights.

    Parameters
    ----------
    frames : (n, rows, cols) ndarray, array-like or iterable of frames
        n >= 2 frames, the rod along rows, row 0 at the top (a falling rod
        moves toward larger rows), integer or float dtype. Besides an
        ndarray: any object with ``shape``, ``dtype`` and slicing along the
        first axis (an h5py Dataset, a memmap), read ``chunk_frames`` at a
        time, or an iterable of (rows, cols) frames, read once (the rod is
        then found on its first ``chunk_frames`` frames unless ``roi`` is
        given). Only the (n, rows) column profiles are kept, so a recording
        larger than memory is processed in chunks, with results identical
        to the in-memory path for the same input (and ``roi``, for a stream).
    frame_interval_s : float, s, optional
        Constant frame interval; or give ``timestamps_s``.
    timestamps_s : (n,) array_like of float, s, optional
        Mid-exposure times, strictly increasing (gaps = dropped frames).
    cm_per_px : float, cm/px, optional
        Image scale; or give ``stripe_pitch_cm`` to measure it from the stripes.
    stripe_pitch_cm : float, cm, optional
        The printed stripe period; then ``cm_per_px = stripe_pitch_cm / pitch_px``.
    preset : {"fast", "balanced", "accurate"}
        See :data:`PRESETS`.
    roi : (row_start, row_stop, col_start, col_stop) or (col_start, col_stop), optional
        Region of the rod; found automatically (:func:`find_rod`) if omitted.
    progress : callable(fraction), optional
        Called as the work advances with a non-decreasing fraction in
        [0, 1], ending with 1.0.
    chunk_frames : int
        Frames read and reduced at a time (memory: one chunk of frames plus
        the float profiles, 4 or 8 bytes per row per frame).
    state_error_model : bool
        Fill ``Track.error_model`` (the rod-map estimator's covariance of
        the position errors, white plus parts correlated along the rod).
        The estimate is then one whose errors it can state: in a view of
        fewer than ``FINE_MAP_VIEW_PX`` (512) rows the irregularity map
        keeps 1 knot/px (2 knots/px there hold a warp of the first pass
        that no residual shows: on the demo's 64-row drops RMS error 26 ->
        6.5 mpx). Default True (the api's pipeline fits with it: through
        camera -> PIV -> fit the pulls of v0, k, d1 are ~1.0 with it,
        bench_fitting table 5, and their RMS 1.3-2.0 on the per-sample
        errors alone, tests/api/pipeline/test_honesty.py's measurement).
        False: ``error_model`` None and, in a short view, the finer map of
        a long one.
    **overrides
        Any field of the preset (e.g. ``sg_window=41``, ``pitch_px=8.0``).
        ``direction`` ("down" default: the falling rod moves toward larger
        rows; "up"; "any") is the rod's one-way motion: a shift of s per
        frame and s - pitch per frame give identical frames and equally
        smooth tracks, so it decides the first step (up to 0.9 pitch per
        frame, ``direction_margin``) and later steps against it are flagged.

    Returns
    -------
    Track

    Raises
    ------
    ValueError
        Bad shapes, non-finite pixels, fewer than 2 frames, missing or
        conflicting times or calibration, unknown preset.
    TypeError
        Non-numeric frames, unknown settings.
    NoStripes
        Fewer than two frames show the stripes.

    Warns
    -----
    RuntimeWarning
        Blank/saturated frames, outliers, very low SNR, steps against the
        declared direction, aliasing risk with direction "any" (also in
        ``quality``).

    Notes
    -----
    z is the paper's axis (Eq. 1): up positive, so ``z = -shift_px * cm_per_px``.
    The SNR in ``quality`` is the peak-to-peak stripe contrast over the
    per-pixel noise sigma of one frame.

    Examples
    --------
    >>> import numpy as np
    >>> d = 0.05 * np.arange(40) ** 2 / 40  # px, falling
    >>> x = np.arange(256)[None, :, None] - d[:, None, None]
    >>> frames = np.broadcast_to(100 + 60 * np.cos(2 * np.pi * x / 7.3), (40, 256, 4))
    >>> tr = track(frames, frame_interval_s=1e-4, cm_per_px=0.01)
    >>> bool(np.allclose(tr.z_cm, -0.01 * d, atol=1e-5))  # 1e-3 px
    True
    """
    if isinstance(chunk_frames, bool) or not isinstance(chunk_frames, int) or chunk_frames < 1:
        raise ValueError(f"`chunk_frames` must be an integer >= 1, got {chunk_frames!r}")
    if not isinstance(state_error_model, bool):
        raise TypeError(f"`state_error_model` must be a bool, got {state_error_model!r}")
    progress = _check_progress(progress)
    source, t_s, roi, settings = _prepare(frames, frame_interval_s, timestamps_s, roi, preset, overrides,
                                          chunk_frames)
    cm_per_px, stripe_pitch_cm = check_calibration(cm_per_px, stripe_pitch_cm)
    if progress is not None:
        progress(0.0)
    with one_blas_thread():
        result = measure(source, t_s, roi, settings, progress=progress,
                         fine_map_view_px=FINE_MAP_VIEW_PX if state_error_model else 0)
    t_s = result.t_s
    scale_rel_err = 0.0
    if cm_per_px is None:
        cm_per_px = stripe_pitch_cm / result.pitch_px
        scale_rel_err = result.scale_rel_err
    n = t_s.size
    valid = result.valid
    index = np.flatnonzero(valid)
    z_px = -result.shift_px
    err_px = result.shift_err_px
    v = np.full(n, np.nan)
    a = np.full(n, np.nan)
    v_err = np.full(n, np.nan)
    a_err = np.full(n, np.nan)
    _, dz, d2z, _, dz_err, d2z_err = local_polynomial(
        t_s[index], z_px[index], err_px[index], window=settings["sg_window"], order=settings["sg_order"]
    )
    v[index], a[index] = dz * cm_per_px, d2z * cm_per_px
    v_err[index], a_err[index] = dz_err * cm_per_px, d2z_err * cm_per_px
    # the print the map misses is common to frames whose views overlap (no white error: not in
    # v_err, a_err), but each frame far from the origin's has its own share (see _measure.measure)
    print_err = 0.0 if result.print_err_px is None else result.print_err_px
    # the warp correction's walk in a long view: an offset of the later frames from the first ones
    # (slow: not in v_err, a_err; see _measure.walk_offset_err)
    offset_err = 0.0 if result.offset_err_px is None else result.offset_err_px
    z_err_px = np.sqrt(err_px**2 + result.origin_err_px**2 + print_err**2 + offset_err**2)
    quality = dict(result.quality)
    quality["dropped_frames"] = _dropped_frames(t_s)
    used = dict(settings)
    used.update(
        roi=list(result.roi),
        pitch_px=result.pitch_px,
        harmonics=result.harmonics,
        cm_per_px=float(cm_per_px),
        stripe_pitch_cm=stripe_pitch_cm,
        calibration="cm_per_px" if stripe_pitch_cm is None else "stripe_pitch_cm",
    )
    track_result = Track(
        t_s=t_s,
        z_cm=z_px * cm_per_px,
        v_cm_s=v,
        a_cm_s2=a,
        z_err_cm=z_err_px * cm_per_px,
        v_err_cm_s=v_err,
        a_err_cm_s2=a_err,
        valid=valid.copy(),
        quality=_json_safe(quality),
        settings=_json_safe(used),
        cm_per_px=float(cm_per_px),
        scale_rel_err=float(scale_rel_err),
        error_model=_error_model(result, cm_per_px) if state_error_model else None,
    )
    if progress is not None:
        progress(1.0)
    return track_result


def _error_model(result, cm_per_px: float) -> ErrorModel | None:
    """The measurement's stated covariance in cm (None when the estimator states no parts)."""
    if result.white_err_px is None or not result.slow_parts:
        return None
    white = np.where(result.valid, result.white_err_px, np.nan) * cm_per_px
    variances = tuple(var * cm_per_px**2 for var, _ in result.slow_parts)
    lengths = tuple(length * cm_per_px for _, length in result.slow_parts)
    return ErrorModel(white, variances, lengths)
