"""The rod-map estimator (all presets): register every frame to the rod's own print.

From the first pass's shifts, the rod's printed profile is learned in rod
coordinates and every frame registered to its slice of it (see
:mod:`._register`):

1. the camera-fixed light ``I(x)`` from the profiles' one-pitch envelopes;
2. a periodic template of the stripes ``T`` (Fourier series of the pitch,
   harmonics above Nyquist resolved by the non-integer pitch; for a
   (near) integer pitch a printed-square-wave template) on a subset of
   frames, which fixes the pattern at sub-pixel scale: a map free at that
   scale could absorb any one-pixel-periodic warp together with a matching
   per-frame error (peak locking);
3. the rod's irregularities ``Delta(u)`` (edge errors, duty, ink) as a
   coarse spline (``map_knots_per_px``, 2 knots/px) in rod coordinates, learned from all frames'
   residuals; the rod map is ``R = T + Delta`` (for a near-integer pitch,
   where the frames sample only a few phases of the period, ``Delta`` is
   left out: it could take part in peak locking);
4. Gauss-Newton on (offset, gain, shift) of every frame against the map;
5. the map learns a slowly varying error of the first pass along with the
   print (the rod is only seen through a window); each frame's stretch
   against the map measures its derivative, and the stretch integrated along
   the rod is removed from the shifts (in bins of at most a quarter of the
   view, ``warp_bin``: the first pass's print-induced error varies over one
   view, and so does the warp the map learns from it);
6. the light is re-fitted, and steps 2-6 repeated ``map_iterations`` times;
7. the final shifts cross-fitted: the frames in two interleaved halves, each
   registered to the map learned from the other, so no frame is measured
   against its own noise (honest residuals and errors). The last warp
   correction, from the stretch of the final (cross-fitted) registration of
   all frames, removes the warp the last map kept (surface release: drift
   1.7 -> 0.7 mpx, RMS/CRLB 1.20 -> 1.10); ``walk_err_px`` is the random
   walk its bins' stretch noise would make, an offset of the later frames
   from the first ones (``measure`` puts it in the per-frame error in views
   shorter than ``FINE_MAP_VIEW_PX``, and beside it, in z_err and the error
   model only, in longer ones: ``walk_offset_err``);
8. peak locking removed (setting ``peak_locking``): the frames and the map
   cannot tell a one-pixel-periodic error of the shifts from a matching
   warp of the map, but the smooth motion can (see :mod:`._peaklock`);
   where it cannot (at rest the error is a constant), the locking's size
   measured where the rod moved, net of the fit's own noise, is the slow
   error ``slow_err_px``.

Each scene is one draw of the slow errors, common to hundreds of frames,
so the fraction of a scene's frames within +-1 z_err scatters around
68 %; pooled over seeds it is 68 % (``bench_velocimetry --honesty-seeds``).

The pitch (and its error, the scale uncertainty) comes from the learned map:
the stripes' phases along the whole seen rod, fitted by a straight line.
"""

from __future__ import annotations

import numpy as np

from . import _register, _square, _template
from ._estimate import Estimate, evenly, normalised
from ._parallel import background, parallel_map
from ._peaklock import peak_locking
from ._profiles import envelope

FINE_KNOTS = 8
FINE_MAP_TRAVEL_PX = 64.0  # travel from which the irregularity map has 2 knots per px ...
FINE_MAP_VIEW_PX = 512  # ... in a view of at least this many rows when the errors are stated (estimate_rodmap)
MODEL_STRETCH = True
WARP_BINS_PER_VIEW = 4  # the warp correction's shift bins are at most the view's length over this


def warp_bin(bin_px: float, length: int) -> float:
    """The warp correction's shift bin (px): ``bin_px`` (setting ``warp_bin_px``), at most a
    quarter of the view of ``length`` rows.

    A frame's stretch measures the warp across its view, so the correction
    can follow warps down to wavelengths of about one view; bins of half a
    wavelength or more cannot (the stretch is averaged in bins and
    interpolated between their centres). With the default 64 px bins in the
    demo's 64-row views (64x16 px, 20 kHz, 27 drops of seed 0) the frames
    kept a warp of wavelengths 85-170 px (the map learns the print at the
    first pass's positions, whose print-induced error varies over one view),
    and the errors of positions 64 px apart differed by 22 mpx^2 (half
    variogram; white 2.7): bins of 16 px left 3.5, of 32 px the same, of
    8 px the same. Views of 256 rows or more keep the 64 px bins.
    """
    return float(min(bin_px, length / WARP_BINS_PER_VIEW))


REST_WEIGHT = 0.001  # a frame at rest counts this fraction of a moving frame in the choice of learning frames
MIN_LEARN_FRAMES = 64  # learning frames at least (spread in time when the rod hardly moves)
REST_FRAMES = 8  # learning frames kept in every rest of at least twice this many frames
MOVING_PX = 0.02  # px per frame above which a frame moves


def along_the_rod(shift_px: np.ndarray, count: int, pitch_px: float) -> np.ndarray:
    """Up to ``count`` frames spread evenly over the recording, rests thinned (sorted indices).

    The map and the light are learned on these frames. Spread evenly in
    time, a long rest (a projectile that stopped, held before release)
    would dominate them: thousands of frames at one position, where the
    camera-fixed light and the rod's print cannot be told apart and every
    sample of the map is seen at one sub-pixel phase (on a 20,000-frame
    recording of the 85 cm drop, 89 % at rest, that made every preset
    1.7-4.8x the bound). So a frame at rest (moving at most ``MOVING_PX``
    since the previous one) counts ``REST_WEIGHT`` of a moving frame: rest
    frames teach the map a warp at their one sub-pixel phase that shifts the
    whole rest (on that recording the rest sat +3.8 / +1.9 / +1.0 / +0.3 mpx
    off the motion at weights 0.2 / 0.05 / 0.01 / 0.001, RMS/CRLB 2.5 / 1.5 /
    1.1 / 0.97), so they are registered to the map, hardly learned from
    (at least ``MIN_LEARN_FRAMES`` frames are learned, spread in time, when
    the rod hardly moves). (Spread
    along the rod's travel instead, the slow frames, most of a decelerating
    recording, get too few: 85 cm, fast, 1.2 -> 1.6-1.9x.) With ``count`` at
    least the number of frames, every moving frame is kept and rests are
    thinned.
    """
    m = shift_px.size
    if m < 3:
        return np.arange(m)
    requested = int(count)
    travel = np.abs(np.diff(shift_px))
    moving = np.concatenate([[True], travel > MOVING_PX])
    step = np.where(moving, 1.0, REST_WEIGHT)
    along = np.cumsum(step) - step[0]
    count = min(int(count), m, int(np.ceil(along[-1])) + 1)  # targets at most one moving frame apart
    targets = np.linspace(0.0, along[-1], count)
    picks = np.unique(np.clip(np.searchsorted(along, targets - 1e-9, side="left"), 0, m - 1))
    floor = min(m, MIN_LEARN_FRAMES, requested)
    if picks.size < floor:  # a rod (almost) always at rest: frames spread in time as well
        picks = np.union1d(picks, evenly(np.arange(m), floor))
    # every long rest keeps a few learning frames, so that each cross-fitted half's map has seen
    # the part of the rod in view there (a rest seen by neither half cannot be registered)
    edges = np.flatnonzero(np.diff(np.concatenate([[1], moving.astype(np.int8), [1]])))
    starts, stops = edges[0::2], edges[1::2]  # runs of frames at rest
    long_rests = np.flatnonzero(stops - starts >= 2 * REST_FRAMES)
    if long_rests.size and requested >= 2 * REST_FRAMES:
        extra = (starts[long_rests, None] + (np.arange(REST_FRAMES)[None, :] + 0.5) / REST_FRAMES
                 * (stops - starts)[long_rests, None]).astype(np.int64)
        picks = np.union1d(picks, extra.ravel())
    return picks


def _initial_light(profiles: np.ndarray, pitch_px: float, degree: int) -> np.ndarray:
    sub = evenly(np.arange(profiles.shape[0]), 256)
    env = envelope(profiles[sub], pitch_px)
    level = env.mean(axis=1, keepdims=True)
    light = np.mean(env / np.where(level != 0, level, 1.0), axis=0)
    s = np.linspace(-1.0, 1.0, light.size)
    light = np.polynomial.legendre.Legendre.fit(s, light, min(degree, light.size - 1))(s)
    return light / light.mean()


def _periodic_template(profiles, shift, offset, gain, light, weights, pitch, harmonics, square, settings):
    """The periodic (or square-wave) template on a subset of the frames."""
    sub = evenly(np.arange(profiles.shape[0]), settings["template_frames"])
    scale = gain[sub, None] * light[None, :]
    y = (profiles[sub] - offset[sub, None]) / np.where(np.abs(scale) > 1e-12, scale, 1e-12)
    if square:
        template, _, _ = _square.fit_square_template(
            normalised(profiles[evenly(sub, 32)]), shift[evenly(sub, 32)], weights, pitch,
            illumination_order=settings["illumination_order"], maxiter=settings.get("square_maxiter", 80),
        )
        # fitted on level-normalised profiles: rescale to y's units by least squares
        model, _ = template.evaluate(shift[sub], _template.centred_x(profiles.shape[1]))
        yc = y - y.mean(axis=1, keepdims=True)
        amp = float(np.sum(yc * model) / max(np.sum(model * model), 1e-300))
        return _Scaled(template, amp)
    return binned_template(y, shift[sub], weights, pitch, harmonics)


def binned_template(flat, shift_px, weights, pitch_px, harmonics, *, bins_per_px=32):
    """Least-squares Fourier-series template, from the profiles binned by stripe phase.

    As `_template.fit_template` (same coefficients' convention and tiny
    curvature penalty), but the samples are first summed in bins of
    1/``bins_per_px`` px of the phase u mod p, so any number of frames
    costs one bincount and the fit is on the bins.
    """
    m, length = flat.shape
    x = _template.centred_x(length)
    nbins = int(np.ceil(pitch_px * bins_per_px))
    phase = np.mod(x[None, :] - shift_px[:, None], pitch_px)
    which = np.minimum((phase * (nbins / pitch_px)).astype(np.int64), nbins - 1).ravel()
    w = np.broadcast_to(weights, flat.shape).ravel()
    sums = np.bincount(which, weights=(flat * weights).ravel(), minlength=nbins)
    counts = np.bincount(which, weights=w, minlength=nbins)
    centres = (np.arange(nbins) + 0.5) * (pitch_px / nbins)
    h = np.arange(1, harmonics + 1)
    ht = np.outer(2.0 * np.pi * centres / pitch_px, h)
    design = np.concatenate([np.ones((nbins, 1)), np.cos(ht), np.sin(ht)], axis=1)
    normal = design.T @ (design * counts[:, None])
    rhs = design.T @ sums
    scale = np.trace(normal) / normal.shape[0]
    penalty = np.concatenate([[0.0], (h / max(harmonics, 1)) ** 4, (h / max(harmonics, 1)) ** 4])
    normal[np.diag_indices_from(normal)] += 1e-7 * scale * penalty + 1e-12 * scale
    solution = np.linalg.solve(normal, rhs)
    coefficients = np.empty(harmonics + 1, dtype=complex)
    coefficients[1:] = solution[1 : harmonics + 1] - 1j * solution[harmonics + 1 :]
    coefficients[0] = 0.0
    return _template.Template(coefficients, float(pitch_px))


class _Rows:
    """The rows ``index`` of ``profiles``, read on demand (no copy of the whole)."""

    def __init__(self, profiles, index):
        self.profiles, self.index = profiles, index
        self.shape = (index.size, profiles.shape[1])

    def __getitem__(self, key):
        return self.profiles[self.index[key]]


def _rows_of(profiles, index: np.ndarray):
    """The rows ``index`` of ``profiles`` without copying them (a slice when contiguous)."""
    if index.size and index[-1] - index[0] + 1 == index.size and isinstance(profiles, np.ndarray):
        return profiles[index[0] : index[-1] + 1]
    if isinstance(profiles, _Rows):
        return _Rows(profiles.profiles, profiles.index[index])
    return _Rows(profiles, index)


class _Scaled:
    """A template times a constant."""

    def __init__(self, template, amplitude):
        self.template, self.amplitude = template, amplitude
        self.pitch_px = template.pitch_px

    def evaluate(self, shift_px, x):
        model, slope = self.template.evaluate(shift_px, x)
        return self.amplitude * model, self.amplitude * slope

    def peak_to_peak(self):
        return abs(self.amplitude) * self.template.peak_to_peak()


def _template_on_knots(template, u_px: np.ndarray, length: int, *, per_period: int = 4096) -> np.ndarray:
    """Template value at rod coordinates u (the map's convention: u = x - d, x from row 0).

    The template is periodic: it is evaluated on ``per_period`` points of
    one period and interpolated (error ~ (p / per_period)^2 / 8 x its
    curvature, below 1e-6 of the contrast).
    """
    p = template.pitch_px
    centre = (length - 1) / 2.0
    grid = np.arange(per_period + 1) * (p / per_period)
    if isinstance(template, _template.Template) and template.harmonics < per_period:
        # T(grid_j) = Re sum_h c_h exp(2 pi i h j / per_period): one inverse FFT
        spectrum = np.zeros(per_period, dtype=complex)
        spectrum[: template.harmonics + 1] = template.coefficients
        values = np.fft.ifft(spectrum).real * per_period
        model = np.append(values, values[0])
    else:
        model = template.evaluate(-grid, np.zeros(1))[0][:, 0]  # T at phase grid: x - d = grid
    return np.interp(np.mod(u_px - centre, p), grid, model)


def map_pitch(rodmap: _register.RodMap, seen: np.ndarray, pitch_px: float):
    """Pitch (px) and its relative 1-sigma error from the stripes' phases along the map.

    The map is cut into one-pitch windows where it was seen; each window's
    fundamental phase against ``pitch_px`` gives that stripe's position; a
    straight line through them (unwrapped) gives the true stripe frequency,
    with the ordinary least-squares error from their scatter (printing
    errors are independent from stripe to stripe).
    """
    k = rodmap.knots_per_px
    u = _register.knot_u(rodmap.origin_px, k, rodmap.coef.size)
    good = seen > 0.5 * np.median(seen[seen > 0]) if np.any(seen > 0) else seen > 0
    if good.sum() < 4 * pitch_px * k:
        return pitch_px, float("nan")
    lo, hi = u[good].min() + 2.0, u[good].max() - 2.0
    starts = np.arange(lo, hi - pitch_px, pitch_px)
    if starts.size < 6:
        return pitch_px, float("nan")
    grid = np.arange(0.0, pitch_px, 0.25)
    points = starts[:, None] + grid[None, :]
    values = rodmap.evaluate_u(points)
    values -= values.mean(axis=1, keepdims=True)
    phasor = np.sum(values * np.exp(-2j * np.pi * points / pitch_px), axis=1)
    ok = np.abs(phasor) > 0.2 * np.median(np.abs(phasor))
    centre = starts[ok] + 0.5 * pitch_px
    phase = np.unwrap(np.angle(phasor[ok]))
    if centre.size < 6:
        return pitch_px, float("nan")
    design = np.stack([np.ones_like(centre), centre - centre.mean()], axis=1)
    coef, resid, *_ = np.linalg.lstsq(design, phase, rcond=None)
    dof = centre.size - 2
    sigma2 = float(np.sum((phase - design @ coef) ** 2) / dof)
    slope_err = np.sqrt(sigma2 / np.sum((centre - centre.mean()) ** 2))
    # phase(u) = 2 pi u (1/p_true - 1/p) + const
    freq = 1.0 / pitch_px + coef[1] / (2.0 * np.pi)
    pitch = 1.0 / freq
    return float(pitch), float(slope_err / (2.0 * np.pi) / freq)


def estimate_rodmap(profiles, index, shift, weights, pitch, harmonics, square, settings, *,
                    t_s=None, means=None, progress=None, fine_map_view_px=0) -> Estimate:
    """Shifts of the frames ``index`` by registration to the learned rod map.

    Parameters
    ----------
    profiles : (n, rows) ndarray
        Column profiles of all frames.
    index : (m,) ndarray of int
        The frames to measure (valid).
    shift : (n,) ndarray, px
        First-pass shifts (unwrapped), used from ``index``.
    weights : (rows,) ndarray
        Row weights (taper).
    pitch, harmonics, square
        Stripe pitch (px), template harmonics and whether the pitch needs
        the printed-square-wave template.
    settings : dict
        Resolved settings: map_iterations, map_frames (the map is learned
        and iterated on up to this many frames, spread along the rod's travel; all frames
        are registered at the end), gn_steps, template_frames, cross_fit,
        map_knots_per_px, warp_bin_px (at most a quarter of the view:
        ``warp_bin``), light_degree.
    means : (m,) ndarray, optional
        The measured frames' profile means (computed here if not given).
    progress : callable(fraction), optional
    fine_map_view_px : int
        With ``map_knots_per_px`` None, the irregularity map has 2 knots/px
        only in views of at least this many rows (``FINE_MAP_VIEW_PX`` when
        the track states its error model; 0, no limit, otherwise).
    """
    p = profiles if index.size == profiles.shape[0] else _Rows(profiles, index)
    m, length = p.shape
    d = np.asarray(shift[index], dtype=float).copy()
    degree = settings["light_degree"]
    learn = along_the_rod(d, settings["map_frames"], pitch)
    # (a first guess, re-fitted after the first registration: fast's 64 template frames are enough)
    light = _initial_light(np.asarray(p[evenly(learn, min(256, settings["template_frames"]))], dtype=float),
                           pitch, degree)
    offset = np.zeros(m)
    if means is not None:
        gain = np.array(means, dtype=float)
    else:
        gain = np.empty(m)
        for first in range(0, m, 8192):
            gain[first : first + 8192] = np.asarray(p[first : first + 8192], dtype=float).mean(axis=1)
    gain /= np.mean(light)
    locking = settings["peak_locking"] and t_s is not None
    coarse = settings["map_knots_per_px"]
    if coarse is None:
        # see PRESETS: finer only where the motion can tell peak locking apart, and (when the errors
        # are stated, fine_map_view_px) in a long view: a map fine enough to follow sharp edges can also hold a warp of the first pass (its
        # print-induced phase error, larger the fewer stripes a view averages), and the warp
        # correction measures a warp only through the frames' stretch across their view. On the
        # demo's 64x16 px drops (bench_fitting table 5: 48 drops) 2 knots/px left a slow error
        # along the rod of ~250 mpx^2 at 1000 px travelled, there even without pixel noise, that
        # no residual shows (RMS error 26 mpx, 1 knot/px: 6.5); in views of 64/128/256 rows of
        # the synthetic camera 2 knots/px gave RMS 9.3/2.6/0.8 mpx, 1 knot/px 4.5/1.4/0.7; on
        # the realistic scenes (512 rows) 2 knots/px is the better (worst RMS/CRLB 1.27 -> 1.15).
        # (track's default, state_error_model=True; without it, and so without this limit, the
        # api's residual-fitted noise misjudged the demo's hollow PP ball group as constant, p 0.19)
        travel = float(np.max(d) - np.min(d)) if m else 0.0
        coarse = 2 if (locking and travel >= FINE_MAP_TRAVEL_PX and length >= fine_map_view_px) else 1
    fine = 32 if square else FINE_KNOTS  # knots/px of the sampled map (kinks of sharp square waves: finer)
    steps = settings["gn_steps"]
    iterations = settings["map_iterations"]
    pl = p if learn.size == m else np.asarray(p[learn])
    # the iterations before the final map may learn (and register) a subset of these (setting warm_frames)
    learn_final, pl_final = learn, pl
    warm = settings["warm_frames"]
    if iterations > 0 and warm is not None and warm < learn.size:
        learn_warm = learn[evenly(np.arange(learn.size), warm)]
        pl_warm = np.asarray(p[learn_warm])
    else:
        learn_warm, pl_warm = learn, pl
    start_learn = d[learn_warm].copy()
    template = combined = grid = None
    err = np.empty(m)
    noise = np.empty(m)
    share = np.zeros(m)
    for iteration in range(iterations + 1):
        final = iteration == iterations
        if final and learn_warm.size < m:
            # carry the learning frames' corrections to the others (smooth in time), then all frames
            moved = d[learn_warm] - start_learn
            others = np.setdiff1d(np.arange(m), learn_warm)
            d[others] += np.interp(others, learn_warm, moved)
            gain[others] = np.interp(others, learn_warm, gain[learn_warm])
            offset[others] = np.interp(others, learn_warm, offset[learn_warm])
        learn, pl = (learn_final, pl_final) if final else (learn_warm, pl_warm)
        dl, al, gl = d[learn], offset[learn], gain[learn]
        origin_c, size_c = _register.map_extent(d, length, coarse)
        origin_f = origin_c
        size_f = (size_c - 4) * fine // coarse + 8
        if template is None or not final:
            template = _periodic_template(pl, dl, al, gl, light, weights, pitch, harmonics, square, settings)
            grid = None
        u_fine = _register.knot_u(origin_f, fine, size_f)
        if grid != (origin_f, size_f):  # the same template on the same knots: the same base map (and its tables)
            base_values = _template_on_knots(template, u_fine, length)
            base = _register.spline_map(base_values, origin_f, fine)
            grid = (origin_f, size_f)
        halves = [np.arange(0, learn.size, 2), np.arange(1, learn.size, 2)]
        if not (final and settings["cross_fit"] and learn.size >= 8):
            halves = [np.arange(learn.size)]

        def half_map(half):
            irregular = _register.learn_map(pl, dl, al, gl, light, origin_c, size_c, coarse, base=base,
                                            frames=half)
            # at a (near) integer pitch even the coarse map could take part in peak locking
            # (the frames sample a few phases of the period): the square wave alone is fitted
            values = base_values if square else base_values + irregular.evaluate_refined(fine // coarse, size_f)
            seen = np.interp(u_fine, _register.knot_u(origin_c, coarse, size_c), irregular.seen)
            return _register.RodMap(origin_f, fine, _register.spline_map(values, origin_f, fine).coef, seen,
                                    seen / (seen + 1.0))

        maps = parallel_map(half_map, halves)  # the halves' maps are independent
        if final:  # the pitch from the map (maps[0], below), on the second core during the registration
            pitch_job = background(map_pitch, maps[0], maps[0].seen, pitch)
        if not final:
            targets, rodmaps = [learn], maps
        elif len(maps) == 1:
            targets, rodmaps = [np.arange(m)], maps
        else:
            # each half against the other's map; frames not learned from alternate between the maps
            owner = np.arange(m) % 2
            owner[learn[halves[0]]] = 0
            owner[learn[halves[1]]] = 1
            targets = [np.flatnonzero(owner == 1), np.flatnonzero(owner == 0)]
            rodmaps = maps
        stretch = np.zeros(m)
        stretch_var = np.zeros(m)
        for target, rodmap in zip(targets, rodmaps):
            sel = target
            reg = _register.register(_rows_of(p, sel), d[sel], offset[sel], gain[sel], light, rodmap,
                                     steps=steps, weights=weights)
            d[sel], offset[sel], gain[sel] = reg.shift_px, reg.offset, reg.gain
            err[sel], noise[sel], stretch[sel] = reg.shift_err_px, reg.noise, reg.frame_stretch
            share[sel] = reg.map_share
            stretch_var[sel] = reg.stretch_var
        if len(rodmaps) == 2:
            # a frame whose view the other half's map never saw is registered to its own half's map
            for target, rodmap in zip(targets, rodmaps[::-1]):
                sel = target[~np.isfinite(err[target])]
                if sel.size:
                    reg = _register.register(_rows_of(p, sel), d[sel], offset[sel], gain[sel], light,
                                             rodmap, steps=steps, weights=weights)
                    d[sel], offset[sel], gain[sel] = reg.shift_px, reg.offset, reg.gain
                    err[sel], noise[sel], stretch[sel] = reg.shift_err_px, reg.noise, reg.frame_stretch
                    share[sel], stretch_var[sel] = reg.map_share, reg.stretch_var
        combined = maps[0]
        if progress is not None:
            progress((iteration + 1) / (iterations + 1))
        if final:
            if iterations > 0:
                # the final (cross-fitted) registration's stretch: the warp the map kept
                correction, slow = _register.warp_correction(
                    d, stretch, 0, bin_px=warp_bin(settings["warp_bin_px"], length), with_error=True,
                    stretch_var=stretch_var if MODEL_STRETCH else None)
                d += correction
            break
        correction = _register.warp_correction(d[learn], stretch[learn], 0,
                                               bin_px=warp_bin(settings["warp_bin_px"], length))
        d[learn] += correction
        light = _register.update_light(pl, d[learn], offset[learn], gain[learn], [combined],
                                       [np.arange(learn.size)], degree=degree)
    lock_err = np.zeros(m)
    if locking:
        correction, lock_err = peak_locking(t_s, d, err, with_error=True)
        d -= correction
    if iterations == 0:
        slow = np.zeros(m)
    map_err = err * np.sqrt(share)
    refined, scale_err = pitch_job.result()
    contrast = np.abs(gain) * template.peak_to_peak() * light.mean()
    return Estimate(
        shift_px=d, shift_err_px=err, contrast=contrast, noise=noise, pitch_px=refined,
        slow_err_px=lock_err, map_err_px=map_err, walk_err_px=slow,
        scale_rel_err=scale_err, estimator="rodmap:square-template" if square else "rodmap",
        frames_used=learn, notes=[], map_knots_per_px=int(coarse),
    )
